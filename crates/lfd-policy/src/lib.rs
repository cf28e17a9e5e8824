//! The policy core: datasets, locally weighted regression over a KD-tree,
//! bandwidth search, dataset support, critique-scaled nearest neighbour,
//! primitive selection, source weighting, and the policy bundle format.
//!
//! In: a [`Dataset`] of observation-action points (each with a stable id,
//! source kind, teacher, primitive label and critique scale) and a task's
//! specs; out: fitted policies ([`LwrPolicy`], [`BcPolicy`], and the
//! composite [`Policy`] that selects among sub-policies by FPS or DWL) whose
//! every [`Prediction`] carries the action, its support distance, the id of
//! the nearest and of the predicting point, and the sub-policy chosen; and
//! the policy bundle as bytes ([`Policy::to_bundle_bytes`],
//! [`PolicyBundle::from_bytes`]). Called by `lfd fit` / `lfd export`
//! (offline), by `lfd-run` on the robot, and by the simulator.
//!
//! The method and its parameters are those of ALGORITHMS.md sections 2, 3,
//! 5, 8 and 9 (thesis chapters 2, 3, 6, 7); the readings this crate adopts
//! where the thesis is ambiguous are documented on the items concerned.
//!
//! This crate does no I/O, reads no clock, starts no thread and draws no
//! random number (a stochastic selection takes its uniform draw as an
//! argument). No NaN or infinite action ever comes out: non-finite
//! observations, empty datasets and dimension mismatches are [`Error`]s.

#![forbid(unsafe_code)]

mod bc;
mod bundle;
mod dataset;
mod dwl;
mod exact;
mod fps;
mod index;
mod loocv;
mod lwr;
mod policy;
mod scaling;
mod selection;
mod support;
pub mod synthetic;
mod tree;

pub use bc::BcPolicy;
pub use bundle::{
    BUNDLE_FORMAT_VERSION, BUNDLE_FORMAT_VERSION_MIN, BUNDLE_MAGIC, BundleCheck, BundleInfo,
    DwlHistoryEntry, PolicyBundle, ProvenanceEntry,
};
pub use dataset::{CritiqueParams, CritiqueReport, CritiqueStep, Dataset, PointMeta, SourceKind};
pub use dwl::{DwlParams, DwlSelector, DwlStep, DwlUpdate, RewardBaseline};
pub use fps::{FPS_K, FpsSelector, FpsTuning, SubPolicyRole, fps_route, tune_fps_bandwidth};
pub use loocv::{
    LOOCV_TRUNCATION_TOLERANCE, LoocvPoint, LoocvReport, default_bandwidth_grid, log_spaced, loocv,
    loocv_grouped, loocv_grouped_naive, loocv_grouped_subsampled, loocv_naive, query_points,
};
pub use lwr::{DEFAULT_TRUNCATION_TOLERANCE, LwrPolicy};
pub use policy::{
    Method, Policy, PolicyKind, PolicySummary, Prediction, Selector, SubPolicy, SubPolicySummary,
};
pub use scaling::KernelScales;
pub use support::{SupportClass, SupportReport, SupportStats};
pub use tree::MAX_OBS_DIM;

/// Everything that can go wrong in this crate. Each variant carries the
/// evidence needed to act on it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A dataset (or sub-policy) with no point was asked to predict or fit.
    #[error("{what}: the dataset is empty")]
    EmptyDataset {
        /// What was being done.
        what: String,
    },
    /// Too few points for the operation (LOOCV needs 2, CV needs a point per fold).
    #[error("{what}: needs at least {needed} points, has {found}")]
    TooFewPoints {
        /// The operation.
        what: &'static str,
        /// Points needed.
        needed: usize,
        /// Points available.
        found: usize,
    },
    /// A vector has the wrong number of values.
    #[error("{what}: expected {expected} values, found {found}")]
    DimensionMismatch {
        /// Which vector.
        what: &'static str,
        /// Length expected.
        expected: usize,
        /// Length found.
        found: usize,
    },
    /// A query observation holds a NaN or an infinity.
    #[error("observation value {index} is not finite ({value})")]
    NonFiniteObservation {
        /// Position in the observation vector.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A dataset value is NaN or infinite.
    #[error("point {id}: {what} value {index} is not finite ({value})")]
    NonFinitePoint {
        /// Point id.
        id: u64,
        /// `observation` or `action`.
        what: &'static str,
        /// Position in the vector.
        index: usize,
        /// The value.
        value: f64,
    },
    /// Two points share an id.
    #[error("point id {id} appears twice")]
    DuplicatePointId {
        /// The id.
        id: u64,
    },
    /// No point has this id.
    #[error("no point has id {id}")]
    UnknownPointId {
        /// The id.
        id: u64,
    },
    /// A critique scale below 1 or not finite.
    #[error("point {id}: critique scale {value} must be finite and >= 1")]
    InvalidCritiqueScale {
        /// Point id.
        id: u64,
        /// The value.
        value: f64,
    },
    /// The observation dimension is outside what the KD-tree supports.
    #[error("observation dimension {dim} is not supported (1..={max})")]
    UnsupportedDimension {
        /// Dimension asked for.
        dim: usize,
        /// Largest supported.
        max: usize,
    },
    /// A parameter is out of its range.
    #[error("parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The value.
        value: f64,
        /// The rule it breaks.
        reason: &'static str,
    },
    /// The KD-tree could not be built.
    #[error("KD-tree construction failed: {reason}")]
    Tree {
        /// Kiddo's explanation.
        reason: String,
    },
    /// The computed action is not finite. Unreachable by construction; kept so
    /// that a bug becomes an error instead of a command.
    #[error("internal: computed action value {index} is not finite ({value})")]
    NonFiniteAction {
        /// Action dimension.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A sub-policy index is out of range.
    #[error("sub-policy {index} does not exist ({count} sub-policies)")]
    UnknownSubPolicy {
        /// Index asked for.
        index: usize,
        /// How many there are.
        count: usize,
    },
    /// The bytes do not start with the bundle magic.
    #[error("not a policy bundle: magic is {found:02x?}")]
    NotABundle {
        /// The first bytes found.
        found: Vec<u8>,
    },
    /// The bundle's format version is not the one this build reads.
    #[error("bundle format version {found} is not supported (this build reads {supported})")]
    UnsupportedFormatVersion {
        /// Version in the file.
        found: u32,
        /// Version this build reads.
        supported: u32,
    },
    /// The bundle's checksum does not match its content.
    #[error("bundle checksum mismatch: recorded sha256 {expected}, content hashes to {found}")]
    ChecksumMismatch {
        /// Checksum recorded in the file (hex).
        expected: String,
        /// Checksum of the content (hex).
        found: String,
    },
    /// The bundle ends early.
    #[error("bundle truncated: {what} needs {needed} bytes, {available} left")]
    Truncated {
        /// Which part.
        what: &'static str,
        /// Bytes needed.
        needed: u64,
        /// Bytes available.
        available: u64,
    },
    /// The bundle holds a policy kind this build does not know.
    #[error("bundle holds a `{kind}` policy, which this build does not know (known: {known})")]
    UnknownPolicyKind {
        /// The kind the manifest names.
        kind: String,
        /// The kinds this build knows.
        known: String,
    },
    /// The manifest is malformed or inconsistent with the arrays.
    #[error("bundle manifest: {reason}")]
    Manifest {
        /// What is wrong.
        reason: String,
    },
    /// The bundle was made for another task or task version.
    #[error(
        "bundle is for task `{found_name}` v{found_version}, expected `{expected_name}` v{expected_version}"
    )]
    TaskMismatch {
        /// Task expected by the caller.
        expected_name: String,
        /// Its version.
        expected_version: u32,
        /// Task recorded in the bundle.
        found_name: String,
        /// Its version.
        found_version: u32,
    },
    /// The bundle's observation or action spec differs from the task's.
    #[error("bundle {what} spec differs from the task's: bundle {found}, task {expected}")]
    SpecMismatch {
        /// `observation` or `action`.
        what: &'static str,
        /// The task's spec (JSON).
        expected: String,
        /// The bundle's spec (JSON).
        found: String,
    },
    /// The bundle was made for another robot profile.
    #[error("bundle is for robot profile `{found}`, expected `{expected}`")]
    RobotProfileMismatch {
        /// Profile expected.
        expected: String,
        /// Profile recorded (or `<none>`).
        found: String,
    },
}

/// Checks a query observation: right length, every value finite.
pub(crate) fn check_query(z: &[f64], dim: usize) -> Result<(), Error> {
    if z.len() != dim {
        return Err(Error::DimensionMismatch {
            what: "observation",
            expected: dim,
            found: z.len(),
        });
    }
    match z.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteObservation {
            index,
            value: z[index],
        }),
        None => Ok(()),
    }
}

/// Checks that a computed action is finite (never fails by construction).
pub(crate) fn check_action(action: &[f64]) -> Result<(), Error> {
    match action.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(Error::NonFiniteAction {
            index,
            value: action[index],
        }),
        None => Ok(()),
    }
}
