//! The `lfd` metadata record: which robot, which profile, which software.

use std::collections::BTreeMap;
use std::path::Path;

use lfd_rmp::RobotProfile;

use crate::LogError;

/// Name of the MCAP Metadata record holding [`LogMetadata`].
pub const LFD_METADATA_NAME: &str = "lfd";
/// Name of the Metadata record mapping interface indexes to names.
pub const INTERFACES_METADATA_NAME: &str = "lfd.interfaces";

/// The git commit this crate was built from ("unknown" outside a checkout).
pub const GIT_HASH: &str = env!("LFD_GIT_HASH");
/// The workspace version.
pub const SOFTWARE_VERSION: &str = env!("CARGO_PKG_VERSION");

const KEY_ROBOT_MODEL: &str = "robot_model";
const KEY_PROFILE_NAME: &str = "profile_name";
const KEY_PROFILE_TOML: &str = "profile_toml";
const KEY_SOFTWARE_VERSION: &str = "software_version";
const KEY_GIT_HASH: &str = "git_hash";
const RESERVED_KEYS: [&str; 5] = [
    KEY_ROBOT_MODEL,
    KEY_PROFILE_NAME,
    KEY_PROFILE_TOML,
    KEY_SOFTWARE_VERSION,
    KEY_GIT_HASH,
];

/// What a log says about its origin. Stored as the MCAP Metadata record
/// `lfd`: the named keys below plus every `extra` entry, with the profile
/// as TOML under `profile_toml`.
#[derive(Debug, Clone, PartialEq)]
pub struct LogMetadata {
    /// Robot model, e.g. `rmp200`.
    pub robot_model: String,
    /// The robot profile in force while recording.
    pub profile: RobotProfile,
    /// Version of the software that wrote the log.
    pub software_version: String,
    /// Git commit of that software.
    pub git_hash: String,
    /// Anything else (task, site, operator...). Keys must not be one of the
    /// named keys.
    pub extra: BTreeMap<String, String>,
}

impl LogMetadata {
    /// Metadata for a log written by this build: version and git hash of
    /// this crate, robot model = profile name.
    pub fn for_this_build(profile: RobotProfile) -> Self {
        Self {
            robot_model: profile.name.clone(),
            profile,
            software_version: SOFTWARE_VERSION.to_string(),
            git_hash: GIT_HASH.to_string(),
            extra: BTreeMap::new(),
        }
    }

    /// The Metadata record's map.
    pub fn to_map(&self, path: &Path) -> Result<BTreeMap<String, String>, LogError> {
        let mut map = BTreeMap::new();
        for (k, v) in &self.extra {
            if RESERVED_KEYS.contains(&k.as_str()) {
                return Err(LogError::Metadata {
                    path: path.to_path_buf(),
                    reason: format!("extra key `{k}` collides with a named metadata field"),
                });
            }
            map.insert(k.clone(), v.clone());
        }
        let profile_toml = toml::to_string(&self.profile).map_err(|e| LogError::Metadata {
            path: path.to_path_buf(),
            reason: format!("profile does not serialize to TOML: {e}"),
        })?;
        map.insert(KEY_ROBOT_MODEL.into(), self.robot_model.clone());
        map.insert(KEY_PROFILE_NAME.into(), self.profile.name.clone());
        map.insert(KEY_PROFILE_TOML.into(), profile_toml);
        map.insert(KEY_SOFTWARE_VERSION.into(), self.software_version.clone());
        map.insert(KEY_GIT_HASH.into(), self.git_hash.clone());
        Ok(map)
    }

    /// Parses the Metadata record's map; `path` names the log in errors.
    pub fn from_map(map: &BTreeMap<String, String>, path: &Path) -> Result<Self, LogError> {
        let get = |k: &str| {
            map.get(k).cloned().ok_or_else(|| LogError::Metadata {
                path: path.to_path_buf(),
                reason: format!("record `{LFD_METADATA_NAME}` has no `{k}`"),
            })
        };
        let profile_toml = get(KEY_PROFILE_TOML)?;
        let source = format!(
            "{} (metadata {LFD_METADATA_NAME}.{KEY_PROFILE_TOML})",
            path.display()
        );
        let profile =
            RobotProfile::from_toml(&profile_toml, &source).map_err(|e| LogError::Metadata {
                path: path.to_path_buf(),
                reason: e.to_string(),
            })?;
        let extra = map
            .iter()
            .filter(|(k, _)| !RESERVED_KEYS.contains(&k.as_str()))
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        Ok(Self {
            robot_model: get(KEY_ROBOT_MODEL)?,
            profile,
            software_version: get(KEY_SOFTWARE_VERSION)?,
            git_hash: get(KEY_GIT_HASH)?,
            extra,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_through_the_map() {
        let mut meta = LogMetadata::for_this_build(RobotProfile::rmp100());
        meta.extra.insert("task".into(), "reach".into());
        let path = Path::new("x.mcap");
        let map = meta.to_map(path).expect("map");
        assert_eq!(map["robot_model"], "rmp100");
        assert_eq!(LogMetadata::from_map(&map, path).expect("parse"), meta);
        assert!(!meta.git_hash.is_empty());
    }

    #[test]
    fn reserved_and_missing_keys_are_errors() {
        let mut meta = LogMetadata::for_this_build(RobotProfile::rmp200());
        meta.extra.insert("git_hash".into(), "x".into());
        let e = meta
            .to_map(Path::new("a.mcap"))
            .expect_err("must fail")
            .to_string();
        assert!(e.contains("a.mcap") && e.contains("git_hash"), "{e}");
        let e = LogMetadata::from_map(&BTreeMap::new(), Path::new("b.mcap"))
            .expect_err("must fail")
            .to_string();
        assert!(e.contains("b.mcap") && e.contains("profile_toml"), "{e}");
    }
}
