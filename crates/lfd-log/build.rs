//! Captures the git commit of the source tree at build time as `LFD_GIT_HASH`
//! (12 hex digits, or "unknown" outside a git checkout), so every log names the
//! software that wrote it. `LFD_GIT_HASH` set in the environment wins, for
//! builds from a source tarball.

use std::path::Path;
use std::process::Command;

fn git(args: &[&str], dir: &Path) -> Option<String> {
    let out = Command::new("git")
        .args(args)
        .current_dir(dir)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let text = String::from_utf8(out.stdout).ok()?;
    let text = text.trim();
    (!text.is_empty()).then(|| text.to_string())
}

fn main() {
    println!("cargo:rerun-if-env-changed=LFD_GIT_HASH");
    let manifest_dir = std::env::var("CARGO_MANIFEST_DIR").unwrap_or_else(|_| ".".into());
    let dir = Path::new(&manifest_dir);
    let hash = std::env::var("LFD_GIT_HASH")
        .ok()
        .filter(|h| !h.is_empty())
        .or_else(|| git(&["rev-parse", "--short=12", "HEAD"], dir))
        .unwrap_or_else(|| "unknown".to_string());
    println!("cargo:rustc-env=LFD_GIT_HASH={hash}");

    // Rebuild when HEAD moves: HEAD itself, the branch ref it names, and
    // packed-refs (where refs live after a gc).
    if let Some(git_dir) = git(&["rev-parse", "--absolute-git-dir"], dir) {
        let git_dir = Path::new(&git_dir);
        println!("cargo:rerun-if-changed={}", git_dir.join("HEAD").display());
        println!(
            "cargo:rerun-if-changed={}",
            git_dir.join("packed-refs").display()
        );
        if let Some(reference) = git(&["symbolic-ref", "-q", "HEAD"], dir) {
            println!(
                "cargo:rerun-if-changed={}",
                git_dir.join(reference).display()
            );
        }
    }
}
