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
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("{}: reading robot profile", path.display()))?;
    Ok(RobotProfile::from_toml(&text, arg)?)
}
