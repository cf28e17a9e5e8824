//! The `--profile` argument shared by subcommands: a built-in name or a
//! TOML file.

use std::path::Path;

use anyhow::Context;
use lfd_rmp::RobotProfile;

/// `rmp200`, `rmp100`, or a path to a profile TOML file (anything ending in
/// `.toml` or containing a path separator).
pub fn load_profile(arg: &str) -> anyhow::Result<RobotProfile> {
    let looks_like_path = arg.ends_with(".toml") || arg.contains('/') || arg.contains('\\');
    if !looks_like_path {
        return Ok(RobotProfile::builtin(arg)?);
    }
    let path = Path::new(arg);
    // A hand-written text input: a regular file, bounded in size.
    let text = lfd_fs::read_text_bounded(path, lfd_fs::TEXT_INPUT_LIMIT_BYTES)
        .context("reading robot profile")?;
    Ok(RobotProfile::from_toml(&text, arg)?)
}
