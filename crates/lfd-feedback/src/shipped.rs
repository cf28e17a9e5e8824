//! Operator sets shipped with the crate (compiled in, parsed on demand).

use lfd_task::{
    ActionSpec, Positioning, RacetrackCamera, RacetrackRanges, Task, TrajectoryFollowing,
};

use crate::Error;
use crate::operators::OperatorSet;

/// A shipped operator-set file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShippedOperatorSet {
    /// Set name (the file's `name`).
    pub name: &'static str,
    /// Path of the file in the repository (shown in errors).
    pub path: &'static str,
    /// The file's text.
    pub text: &'static str,
}

/// Every shipped set: thesis Table 5.1 (trajectory following) and Table 5.3
/// (spatial positioning), both hand-made and so under
/// [`crate::Constraint::Limits`], and Table 5.3 under
/// [`crate::Constraint::Eta`] (`positioning-table-5-3-eta`, meant for the
/// task `positioning-with-action`, the thesis's 4.2.3 remedy; chosen by
/// name, never a default); Table 7.1 (the simplified racetrack, made by
/// the principled approach and so under [`crate::Constraint::Eta`]). Table
/// 6.1 is the chapter 6 racetrack's (built by the principled approach,
/// line 1432, so under eta too).
pub const SHIPPED_OPERATOR_SETS: [ShippedOperatorSet; 5] = [
    ShippedOperatorSet {
        name: "trajectory-table-5-1",
        path: "crates/lfd-feedback/operators/trajectory-table-5-1.toml",
        text: include_str!("../operators/trajectory-table-5-1.toml"),
    },
    ShippedOperatorSet {
        name: "positioning-table-5-3",
        path: "crates/lfd-feedback/operators/positioning-table-5-3.toml",
        text: include_str!("../operators/positioning-table-5-3.toml"),
    },
    ShippedOperatorSet {
        name: "positioning-table-5-3-eta",
        path: "crates/lfd-feedback/operators/positioning-table-5-3-eta.toml",
        text: include_str!("../operators/positioning-table-5-3-eta.toml"),
    },
    ShippedOperatorSet {
        name: "racetrack-table-7-1",
        path: "crates/lfd-feedback/operators/racetrack-table-7-1.toml",
        text: include_str!("../operators/racetrack-table-7-1.toml"),
    },
    ShippedOperatorSet {
        name: "racetrack-table-6-1",
        path: "crates/lfd-feedback/operators/racetrack-table-6-1.toml",
        text: include_str!("../operators/racetrack-table-6-1.toml"),
    },
];

/// The shipped set `name`, compiled for `spec`.
pub fn shipped_operator_set(name: &str, spec: &ActionSpec) -> Result<OperatorSet, Error> {
    let shipped = SHIPPED_OPERATOR_SETS
        .iter()
        .find(|s| s.name == name)
        .ok_or_else(|| Error::UnknownOperatorSet {
            name: name.to_owned(),
            known: SHIPPED_OPERATOR_SETS
                .iter()
                .map(|s| s.name)
                .collect::<Vec<_>>()
                .join(", "),
        })?;
    OperatorSet::parse(shipped.path, shipped.text, spec)
}

/// Name of the shipped set the thesis used for a task, if there is one.
pub fn default_operator_set_name(task_name: &str) -> Option<&'static str> {
    match task_name {
        Positioning::NAME | Positioning::NAME_WITH_ACTION => Some("positioning-table-5-3"),
        TrajectoryFollowing::NAME => Some("trajectory-table-5-1"),
        RacetrackRanges::NAME => Some("racetrack-table-7-1"),
        RacetrackCamera::NAME => Some("racetrack-table-6-1"),
        _ => None,
    }
}

/// The thesis's operator set for `task`, or only the baseline operators of
/// its action spec when the thesis gave none.
pub fn default_operator_set(task: &dyn Task) -> Result<OperatorSet, Error> {
    let spec = task.action_spec();
    match default_operator_set_name(task.name()) {
        Some(name) => shipped_operator_set(name, &spec),
        None => OperatorSet::baseline(&spec),
    }
}
