//! Files: hashing, atomic writes, names recorded in outputs, bounded reads
//! of regular input files. All output goes through `lfd-fs`.

use std::fs::File;
use std::io::Read;
use std::path::Path;

use sha2::{Digest, Sha256};

use crate::Error;

/// SHA-256 (hex) of bytes.
pub fn sha256_bytes(bytes: &[u8]) -> String {
    format!("{:x}", Sha256::digest(bytes))
}

/// SHA-256 (hex) of a file's content, streamed. The file must be a
/// regular file (a FIFO or a device is refused, never read without end).
pub fn sha256_file(path: &Path) -> Result<String, Error> {
    let mut file = open_input(path)?;
    let mut hasher = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        match file.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => hasher.update(&buf[..n]),
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(Error::io(path, "read", e)),
        }
    }
    Ok(format!("{:x}", hasher.finalize()))
}

/// The file name of `path` (no directory), as outputs record inputs: the
/// same inputs give the same bytes wherever the work tree is.
pub fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Opens an input, refusing anything but a regular file (a FIFO with no
/// writer, a terminal or a device would hang or never end).
pub fn open_input(path: &Path) -> Result<File, Error> {
    Ok(lfd_fs::open_regular(path)?)
}

/// Refuses an output that is the same file as one of `inputs` (through a
/// symlink, a hard link, `./` or `..`), before anything is computed or
/// written.
pub fn check_output(out: &Path, inputs: &[&Path]) -> Result<(), Error> {
    Ok(lfd_fs::check_output(out, inputs)?)
}

/// Writes `bytes` to `path` through `lfd-fs`: an exclusive temporary beside
/// it (never a followed link), synced, then renamed into place; a crash
/// leaves the old file or the new one, never half, and a failure removes the
/// temporary and names `path`, not the temporary. The directory is created
/// if missing.
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    lfd_fs::create_parent_dir(path)?;
    Ok(lfd_fs::write_atomically(path, bytes)?)
}

/// Reads a hand-written text input (annotation, operator set, pipeline
/// file): a regular UTF-8 file of at most
/// [`lfd_fs::TEXT_INPUT_LIMIT_BYTES`].
pub fn read_text(path: &Path) -> Result<String, Error> {
    Ok(lfd_fs::read_text_bounded(
        path,
        lfd_fs::TEXT_INPUT_LIMIT_BYTES,
    )?)
}

/// The size limit of a machine-written JSON report read back (fit and
/// evaluation reports, run outcomes): 1 GiB, far above the largest
/// evaluation the `--goals` bound allows.
pub const REPORT_INPUT_LIMIT_BYTES: u64 = 1 << 30;

/// Reads a JSON report this crate wrote (a regular file of at most
/// [`REPORT_INPUT_LIMIT_BYTES`]).
pub fn read_report_text(path: &Path) -> Result<String, Error> {
    Ok(lfd_fs::read_text_bounded(path, REPORT_INPUT_LIMIT_BYTES)?)
}

/// Reads a whole regular file (a bundle, a training set).
pub fn read_bytes(path: &Path) -> Result<Vec<u8>, Error> {
    Ok(lfd_fs::read_bounded(path, u64::MAX)?)
}

/// 1-based line of the first line of `text` whose first word is `key`
/// (`key =` or `key=`), 0 if there is none. Used to point at a field of a
/// TOML file whose parser does not expose its spans.
pub fn line_of_key(text: &str, key: &str) -> usize {
    for (i, line) in text.lines().enumerate() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return i + 1;
        }
    }
    0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_are_found_and_prefixes_are_not_confused() {
        let text = "version = 1\n[execution]\nlog_sha256_x = 2\n  log_sha256 = \"ab\"\nepisode=3\n";
        assert_eq!(line_of_key(text, "log_sha256"), 4);
        assert_eq!(line_of_key(text, "episode"), 5);
        assert_eq!(line_of_key(text, "missing"), 0);
    }

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("lfd-pipeline-files-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch");
        dir
    }

    fn hidden(dir: &Path) -> Vec<String> {
        std::fs::read_dir(dir)
            .expect("dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .filter(|n| n.starts_with('.'))
            .collect()
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = scratch("write");
        let path = dir.join("sub/out.txt");
        write_atomically(&path, b"one").expect("write");
        write_atomically(&path, b"two").expect("rewrite");
        assert_eq!(std::fs::read(&path).expect("read"), b"two");
        assert!(hidden(&dir.join("sub")).is_empty());
        assert_eq!(sha256_bytes(b"two"), sha256_file(&path).expect("hash"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn the_old_fixed_temporary_name_is_not_followed() {
        // The old writer created `.NAME.tmp-PID` with create-and-truncate:
        // a link planted there had its target overwritten.
        let dir = scratch("link");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, b"precious").expect("victim");
        let path = dir.join("fit.json");
        let old = dir.join(format!(".fit.json.tmp-{}", std::process::id()));
        std::os::unix::fs::symlink(&victim, &old).expect("plant");
        write_atomically(&path, b"{}").expect("write");
        assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
        assert_eq!(std::fs::read(&path).expect("out"), b"{}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn text_inputs_are_bounded_and_regular() {
        let e = read_text(Path::new("/dev/zero")).expect_err("a device");
        assert!(e.to_string().contains("not a regular file"), "{e}");
        let e = sha256_file(Path::new("/dev/zero")).expect_err("a device");
        assert!(e.to_string().contains("/dev/zero"), "{e}");
        let dir = scratch("big");
        let big = dir.join("big.toml");
        let f = File::create(&big).expect("create");
        f.set_len(lfd_fs::TEXT_INPUT_LIMIT_BYTES + 1).expect("grow");
        let e = read_text(&big).expect_err("too large");
        assert!(e.to_string().contains("larger than"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
