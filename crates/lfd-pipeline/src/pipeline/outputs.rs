//! What stages produce: the records `run` writes and `report` reads
//! (practice runs, kept policies, evaluations, stage outputs).

use std::path::PathBuf;

use lfd_log::Goal;
use serde::{Deserialize, Serialize};

use super::spec::Improvement;
use crate::eval::EvalSummary;

/// Outcome of a practice execution, as the teacher and the report see it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunOutcome {
    /// Task success (true pose).
    pub success: bool,
    /// Final position error (m).
    pub position_error_m: f64,
    /// Final heading error (rad).
    pub heading_error_rad: f64,
    /// Duration (s).
    pub duration_s: f64,
    /// Why it ended.
    pub end: String,
}

impl RunOutcome {
    /// The outcome of a simulated episode.
    pub fn of(r: &lfd_world::EpisodeResult) -> Self {
        Self {
            success: r.success(),
            position_error_m: r.position_error_m(),
            heading_error_rad: r.heading_error_rad(),
            duration_s: r.duration_s(),
            end: r.end.as_text(),
        }
    }
}

/// One practice run, after it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PracticeRun {
    /// Runs completed (1-based).
    pub run: usize,
    /// The practice goal.
    pub goal: Goal,
    /// What the run added.
    pub improvement: Improvement,
    /// The execution's outcome (feedback runs).
    pub outcome: Option<RunOutcome>,
    /// The teacher's verdict (feedback runs).
    pub verdict: Option<String>,
    /// The same start run again with the policy after this run's feedback
    /// (practice stages with `reexecute`; the outcome itself when the
    /// feedback changed nothing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rerun: Option<RunOutcome>,
    /// Items in the teacher's annotation (0: none written).
    pub items: usize,
    /// Training-set size after the run.
    pub points: u64,
    /// Datasets used after the run (a prefix of the stage's list).
    pub datasets: usize,
    /// Annotations used after the run (a prefix of the stage's list).
    pub annotations: usize,
    /// The bundle after the run (relative to the output directory).
    pub bundle: String,
    /// A `dwl` policy's sources after the run (Figs. 7.3 and 7.4).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights: Option<SourceWeights>,
}

/// A `dwl` policy's sources after a practice run: what thesis Fig. 7.3
/// plots (weights and each source's share of the data) and the run's own
/// figures, Fig. 7.4's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SourceWeights {
    /// Source names, in the policy's order.
    pub sources: Vec<String>,
    /// `ln w` of each source.
    pub log_weights: Vec<f64>,
    /// Points of each source.
    pub points: Vec<u64>,
    /// The run's completion, as its weight update read it (fraction).
    pub completion: f64,
    /// The run's mean speed, as its weight update read it (m/s).
    pub mean_speed_mps: f64,
}

impl SourceWeights {
    /// Each source's normalized weight `w / sum w`, from the log weights
    /// (shifted by their largest, so none overflows).
    pub fn normalized(&self) -> Vec<f64> {
        let max = self
            .log_weights
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        let total: f64 = self.log_weights.iter().map(|l| (l - max).exp()).sum();
        self.log_weights
            .iter()
            .map(|l| (l - max).exp() / total)
            .collect()
    }
}

/// A kept policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Practice runs completed when it was kept.
    pub run: usize,
    /// Bundle (relative to the output directory).
    pub bundle: String,
    /// Points.
    pub points: u64,
}

/// One evaluation in an evaluate stage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalEntry {
    /// The stage whose policy it is.
    pub stage: String,
    /// Practice runs completed.
    pub run: usize,
    /// Points in the policy.
    pub points: u64,
    /// Whether this is the stage's final policy.
    pub final_policy: bool,
    /// The report (relative to the output directory).
    pub report: String,
    /// Its summary.
    pub summary: EvalSummary,
    /// Set for a programmed reference controller (then `stage` is
    /// `reference:NAME`, which no stage can be named).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<lfd_world::ReferencePolicy>,
}

/// What a stage produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct StageOutput {
    /// Logs (demonstrate).
    pub logs: Vec<PathBuf>,
    /// Steps datasets (convert; train and practice: those they use).
    pub datasets: Vec<PathBuf>,
    /// Annotation files used.
    pub annotations: Vec<PathBuf>,
    /// The final training set.
    pub training_set: Option<PathBuf>,
    /// The final bundle.
    pub bundle: Option<PathBuf>,
    /// Its points.
    pub points: u64,
    /// Practice runs.
    pub runs: Vec<PracticeRun>,
    /// Kept policies (run 0 is the starting policy).
    pub snapshots: Vec<Snapshot>,
    /// History file (practice) or summary file (evaluate).
    pub summary_file: Option<PathBuf>,
    /// Evaluations (evaluate).
    pub evals: Vec<EvalEntry>,
    /// The report (report).
    pub report: Option<PathBuf>,
    /// Policy kind (train and practice).
    pub policy: lfd_policy::PolicyKind,
    /// Whether takeover steps enter its training sets as demonstration
    /// points (train and practice).
    pub takeover_as_demonstration: bool,
    /// `dwl`: sources selected with the LOOCV bandwidth (train and
    /// practice).
    pub dwl_selection_loocv: bool,
}
