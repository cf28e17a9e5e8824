//! The execution-log contract, written once: what an execution log (a run of
//! a policy, by `lfd-run` on the robot or by the simulator's worlds, which
//! run the same loop) holds beside the raw frames, and the builders of its
//! metadata records.
//!
//! - `/policy/step`: one record per command the runtime sent
//!   (`lfd_control::StepRecord`, `schemas/policy-step.schema.json`);
//! - `/run/event`: the control core's safety events
//!   (`lfd_control::CoreEvent`, `schemas/run-event.schema.json`);
//! - the policy bundle the run executed, attached with
//!   [`BUNDLE_MEDIA_TYPE`];
//! - the metadata record [`RUN_METADATA_NAME`] (`lfd.run`, [`RunMetadata`]):
//!   what a replay needs besides the bundle and the `lfd` record, with the
//!   policy's summary (`policy`) and the selection seed (`selection_seed`);
//! - the metadata record [`RUN_SUMMARY_METADATA_NAME`] (`run_summary`,
//!   [`RunSummaryRecord`]): the final counters.
//!
//! The writers (`lfd-runtime`), replay, `lfd convert` and `lfd review` all
//! take these names from here.

use std::collections::BTreeMap;

/// Channel of the runtime's step records.
pub const POLICY_STEP_TOPIC: &str = "/policy/step";
/// Schema name of `/policy/step`.
pub const POLICY_STEP_SCHEMA_NAME: &str = "lfd.PolicyStep";
/// JSON Schema of `/policy/step` (`schemas/policy-step.schema.json`).
pub const POLICY_STEP_SCHEMA_JSON: &str = include_str!("../../../schemas/policy-step.schema.json");
/// Channel of the control core's safety events.
pub const RUN_EVENT_TOPIC: &str = "/run/event";
/// Schema name of `/run/event`.
pub const RUN_EVENT_SCHEMA_NAME: &str = "lfd.RunEvent";
/// JSON Schema of `/run/event` (`schemas/run-event.schema.json`).
pub const RUN_EVENT_SCHEMA_JSON: &str = include_str!("../../../schemas/run-event.schema.json");
/// Metadata record with what a replay needs: the core's configuration, the
/// start time, the interface, the bundle's name and checksum.
pub const RUN_METADATA_NAME: &str = "lfd.run";
/// Metadata record with an execution's final counters.
pub const RUN_SUMMARY_METADATA_NAME: &str = "run_summary";
/// Media type of the attached policy bundle.
pub const BUNDLE_MEDIA_TYPE: &str = "application/x-lfd-policy-bundle";

/// The `lfd.run` record.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RunMetadata {
    /// Which program ran the loop (`lfd-run`, or a world of the simulator:
    /// `lfd-sim`).
    pub runtime: String,
    /// The control core's start time (ns since the Unix epoch).
    pub start_time_ns: u64,
    /// The interface the robot was on.
    pub iface: String,
    /// Task name.
    pub task: String,
    /// Task version.
    pub task_version: u32,
    /// The control core's configuration as JSON (`lfd_control::ControlConfig`).
    pub control_config_json: String,
    /// The limits in force as JSON (`lfd_control::Limits`).
    pub limits_json: String,
    /// The bundle's attachment name.
    pub bundle_name: Option<String>,
    /// The bundle's checksum (hex SHA-256).
    pub bundle_sha256: Option<String>,
    /// The running policy's kind and sub-policies as JSON
    /// (`lfd_policy::PolicySummary`), key `policy`; kept as text so this
    /// crate needs no policy types. Absent in logs written before policy
    /// kinds existed.
    pub policy_json: Option<String>,
    /// The seed of the control core's selection draw stream (DWL source
    /// selection), key `selection_seed`, decimal. Written for every run;
    /// absent in older logs.
    pub selection_seed: Option<u64>,
}

impl RunMetadata {
    /// The record as the log stores it.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("runtime".into(), self.runtime.clone());
        m.insert("start_time_ns".into(), self.start_time_ns.to_string());
        m.insert("iface".into(), self.iface.clone());
        m.insert("task".into(), self.task.clone());
        m.insert("task_version".into(), self.task_version.to_string());
        m.insert("control_config".into(), self.control_config_json.clone());
        m.insert("limits".into(), self.limits_json.clone());
        if let Some(n) = &self.bundle_name {
            m.insert("bundle_name".into(), n.clone());
        }
        if let Some(h) = &self.bundle_sha256 {
            m.insert("bundle_sha256".into(), h.clone());
        }
        if let Some(p) = &self.policy_json {
            m.insert("policy".into(), p.clone());
        }
        if let Some(seed) = self.selection_seed {
            m.insert("selection_seed".into(), seed.to_string());
        }
        m
    }

    /// The record read back; the error names the missing or bad key.
    pub fn from_map(m: &BTreeMap<String, String>) -> Result<Self, String> {
        let get = |k: &str| {
            m.get(k)
                .cloned()
                .ok_or_else(|| format!("`{RUN_METADATA_NAME}` has no `{k}`"))
        };
        let number = |k: &str| -> Result<u64, String> {
            get(k)?
                .parse()
                .map_err(|e| format!("`{RUN_METADATA_NAME}` `{k}`: {e}"))
        };
        Ok(Self {
            runtime: get("runtime")?,
            start_time_ns: number("start_time_ns")?,
            iface: get("iface")?,
            task: get("task")?,
            task_version: u32::try_from(number("task_version")?)
                .map_err(|e| format!("`{RUN_METADATA_NAME}` `task_version`: {e}"))?,
            control_config_json: get("control_config")?,
            limits_json: get("limits")?,
            bundle_name: m.get("bundle_name").cloned(),
            bundle_sha256: m.get("bundle_sha256").cloned(),
            policy_json: m.get("policy").cloned(),
            selection_seed: m
                .get("selection_seed")
                .map(|v| {
                    v.parse()
                        .map_err(|e| format!("`{RUN_METADATA_NAME}` `selection_seed` `{v}`: {e}"))
                })
                .transpose()?,
        })
    }
}

/// The `run_summary` record.
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummaryRecord {
    /// The end reason as text (`goal_reached`, `stop_request`, ...).
    pub end: String,
    /// Whether the task's success criterion held at the end (odometry).
    pub success: Option<bool>,
    /// Episode duration (s).
    pub duration_s: f64,
    /// Distance from the final odometry pose to the goal position (m).
    pub goal_distance_m: f64,
    /// 0x413 frames sent.
    pub frames_sent: u64,
    /// Of those, with non-zero motion.
    pub moving_frames: u64,
    /// Frames received on the robot's interface.
    pub frames_received: u64,
    /// The control core's counters, by name (`steps`, `drive_steps`, ...).
    pub counters: Vec<(&'static str, u64)>,
}

impl RunSummaryRecord {
    /// The record as the log stores it.
    pub fn to_map(&self) -> BTreeMap<String, String> {
        let mut m = BTreeMap::new();
        m.insert("end".into(), self.end.clone());
        m.insert(
            "success".into(),
            self.success
                .map_or_else(|| "unknown".into(), |b| b.to_string()),
        );
        m.insert("duration_s".into(), format!("{:.3}", self.duration_s));
        m.insert(
            "goal_distance_m".into(),
            format!("{:.4}", self.goal_distance_m),
        );
        m.insert("frames_sent".into(), self.frames_sent.to_string());
        m.insert("moving_frames".into(), self.moving_frames.to_string());
        m.insert("frames_received".into(), self.frames_received.to_string());
        for (k, v) in &self.counters {
            m.insert((*k).into(), v.to_string());
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_metadata_round_trips_and_names_what_is_missing() {
        let m = RunMetadata {
            runtime: "lfd-run".into(),
            start_time_ns: 1_767_225_600_000_000_000,
            iface: "can0".into(),
            task: "positioning".into(),
            task_version: 1,
            control_config_json: "{}".into(),
            limits_json: "{}".into(),
            bundle_name: Some("p.lfdb".into()),
            bundle_sha256: None,
            policy_json: Some(r#"{"kind":"dwl","sub_policies":[]}"#.into()),
            selection_seed: Some(u64::MAX),
        };
        let map = m.to_map();
        assert_eq!(map["policy"], r#"{"kind":"dwl","sub_policies":[]}"#);
        assert_eq!(map["selection_seed"], "18446744073709551615");
        assert_eq!(RunMetadata::from_map(&map), Ok(m));
        let mut broken = map.clone();
        broken.remove("iface");
        assert_eq!(
            RunMetadata::from_map(&broken),
            Err("`lfd.run` has no `iface`".into())
        );
    }

    #[test]
    fn run_metadata_without_policy_or_seed_reads_as_none_and_a_bad_seed_is_named() {
        let mut map = RunMetadata {
            runtime: "lfd-run".into(),
            start_time_ns: 1,
            iface: "can0".into(),
            task: "positioning".into(),
            task_version: 1,
            control_config_json: "{}".into(),
            limits_json: "{}".into(),
            bundle_name: None,
            bundle_sha256: None,
            policy_json: None,
            selection_seed: None,
        }
        .to_map();
        assert!(!map.contains_key("policy") && !map.contains_key("selection_seed"));
        let old = RunMetadata::from_map(&map).expect("an old record reads");
        assert_eq!((old.policy_json, old.selection_seed), (None, None));
        map.insert("selection_seed".into(), "-3".into());
        let e = RunMetadata::from_map(&map).expect_err("a negative seed is refused");
        assert!(e.contains("`selection_seed` `-3`"), "{e}");
    }

    #[test]
    fn schemas_are_json_with_titles() {
        for text in [POLICY_STEP_SCHEMA_JSON, RUN_EVENT_SCHEMA_JSON] {
            let v: serde_json::Value = serde_json::from_str(text).expect("schema parses");
            assert!(v["title"].is_string());
        }
    }

    #[test]
    fn summary_writes_unknown_success_and_fixed_decimals() {
        let s = RunSummaryRecord {
            end: "goal_reached".into(),
            success: None,
            duration_s: 1.23456,
            goal_distance_m: 0.123456,
            frames_sent: 3,
            moving_frames: 2,
            frames_received: 100,
            counters: vec![("steps", 3)],
        };
        let m = s.to_map();
        assert_eq!(m["success"], "unknown");
        assert_eq!(m["duration_s"], "1.235");
        assert_eq!(m["goal_distance_m"], "0.1235");
        assert_eq!(m["steps"], "3");
    }
}
