//! `dwl update`: a `dwl` bundle and the logs of runs it made to a bundle
//! with updated source weights (thesis 7.1.2, Algorithm 6; ALGORITHMS
//! section 9).
//!
//! Each run's log is converted (in a temporary directory beside the
//! output, removed afterwards) so that its steps are read exactly as
//! `lfd apply` reads them. Per execution episode, in the order given:
//! - the steps: each step's source is the `sub_policy` the runtime logged,
//!   with the `selection_probability` it was drawn with;
//! - the outcome: `completion`, the fraction of the task completed, and the
//!   mean linear speed `mean |v|` (m/s) over the episode's steps. For a
//!   goal-reaching task completion is `1 - d_T / d_0` clamped to [0, 1],
//!   with `d_0` and `d_T` the distances from the first and the last pose to
//!   the goal (project reading: the thesis's racetrack measures the fraction
//!   of the track driven); for a racetrack run (its log carries the track)
//!   the task's own figures, the fraction of the track completed and the
//!   mean executed speed (thesis 7.2.1.3, Eq. 7.7);
//! - [`lfd_policy::DwlSelector::update`]: reward against the running
//!   baseline, shared by contribution, scaled by the inverse mean selection
//!   probability, added to the log weights.
//!
//! A log that another policy ran (its recorded policy summary differs from
//! the bundle's) is refused. The new bundle keeps the old one's provenance
//! and appends each update to `dwl_history`.

use std::path::{Path, PathBuf};

use lfd_dataset::{ConvertOptions, convert, episode_rows, read_steps};
use lfd_policy::{DwlHistoryEntry, DwlStep, PolicyKind, PolicySummary, ProvenanceEntry, Selector};
use serde::Serialize;

use crate::Error;
use crate::export::read_bundle;
use crate::files::{check_output, file_name, sha256_bytes, sha256_file, write_atomically};

/// What `dwl update` did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DwlUpdateReport {
    /// The new bundle.
    pub out: PathBuf,
    /// Its SHA-256.
    pub sha256: String,
    /// Source names, in the policy's order.
    pub sources: Vec<String>,
    /// `ln w_i` before the updates.
    pub log_weights_before: Vec<f64>,
    /// One entry per execution applied.
    pub updates: Vec<DwlHistoryEntry>,
}

/// Fraction of a goal-reaching task completed: `1 - d_T / d_0`, clamped to
/// [0, 1] (1 when the run started at the goal).
pub fn goal_completion(first_xy: [f64; 2], last_xy: [f64; 2], goal_xy: [f64; 2]) -> f64 {
    let d = |p: [f64; 2]| (p[0] - goal_xy[0]).hypot(p[1] - goal_xy[1]);
    let d0 = d(first_xy);
    if d0 <= 0.0 {
        return 1.0;
    }
    (1.0 - d(last_xy) / d0).clamp(0.0, 1.0)
}

/// A racetrack run's completion (fraction of the track, from the task's
/// `completion_percent`) and mean speed (the task's `mean_speed_mps`), on
/// the odometry poses the robot logged: the robot's own view of its run,
/// as every other figure of `lfd dwl update`.
fn track_outcome(
    task: &dyn lfd_task::Task,
    track: &std::sync::Arc<lfd_track::Track>,
    rows: &[lfd_dataset::StepRecord],
    path: &Path,
) -> Result<(f64, f64), Error> {
    let trace: Vec<lfd_task::TraceStep> = rows
        .iter()
        .map(|r| lfd_task::TraceStep::from_pose(r.t_s, r.pose, r.v_mps, r.omega_radps))
        .collect();
    let metrics = task
        .metrics(&trace, &lfd_task::TaskContext::track(track.clone()))
        .map_err(|e| Error::bad(path, format!("the run's track metrics: {e}")))?;
    let get = |name: &str| {
        metrics
            .get(name)
            .ok_or_else(|| Error::bad(path, format!("task `{}` gives no `{name}`", task.name())))
    };
    Ok((get("completion_percent")? / 100.0, get("mean_speed_mps")?))
}

/// Runs `dwl update`.
pub fn dwl_update(
    bundle_path: &Path,
    logs: &[PathBuf],
    out: &Path,
) -> Result<DwlUpdateReport, Error> {
    let mut inputs: Vec<&Path> = vec![bundle_path];
    inputs.extend(logs.iter().map(PathBuf::as_path));
    check_output(out, &inputs)?;
    if logs.is_empty() {
        return Err(Error::bad(bundle_path, "no run log given"));
    }
    let mut bundle = read_bundle(bundle_path)?;
    let kind = bundle.policy.kind();
    if kind != PolicyKind::Dwl {
        return Err(Error::bad(
            bundle_path,
            format!(
                "a `{kind}` bundle has no source weights: `lfd dwl update` takes a `dwl` bundle"
            ),
        ));
    }
    let Selector::Dwl(mut selector) = bundle.policy.selector().clone() else {
        return Err(Error::bad(
            bundle_path,
            "a `dwl` bundle without a DWL selector",
        ));
    };
    let summary = bundle.policy.summary();
    let sources: Vec<String> = summary
        .sub_policies
        .iter()
        .map(|s| s.name.clone())
        .collect();
    let before = selector.log_weights.clone();

    let scratch = lfd_fs::PendingDir::create(&out.with_extension("dwl-steps"))?;
    let steps_path = scratch.path().join("runs.parquet");
    let task = bundle.policy.task_name().to_owned();
    let task_impl = lfd_task::task_by_name(&task).map_err(|source| Error::Task {
        path: bundle_path.to_path_buf(),
        source,
    })?;
    convert(&ConvertOptions::new(logs.to_vec(), &task, &steps_path))?;
    let (manifest, rows) = read_steps(&steps_path)?;
    // The converter lists the logs in the order given.
    let log_path = |sha: &str| -> (PathBuf, String) {
        let input = manifest.inputs.iter().position(|l| l.sha256 == sha);
        let path = input
            .and_then(|i| logs.get(i))
            .cloned()
            .unwrap_or_else(|| PathBuf::from(format!("log sha256 {sha}")));
        (path, sha.to_owned())
    };
    let mut updates = Vec::new();
    for episode in
        episode_rows(&manifest, rows).map_err(|reason| Error::bad(&steps_path, reason))?
    {
        if episode.kind != "execution" {
            continue;
        }
        let (path, sha) = log_path(&episode.log_sha256);
        let recorded: Option<PolicySummary> = episode
            .policy
            .as_ref()
            .and_then(|v| serde_json::from_value(v.clone()).ok());
        if recorded.as_ref() != Some(&summary) {
            return Err(Error::Mismatch {
                path,
                reason: format!(
                    "episode {} was not run by {} (the policy its log records differs, or it \
                     records none): a weight update needs the runs of the bundle it updates",
                    episode.episode_id,
                    bundle_path.display()
                ),
            });
        }
        let applied = bundle
            .info
            .dwl_history
            .iter()
            .chain(&updates)
            .any(|h| h.log.sha256 == sha && h.episode_id == episode.episode_id);
        if applied {
            return Err(Error::Mismatch {
                path,
                reason: format!(
                    "episode {} has already updated these weights (the bundle's dwl_history \
                     lists it): each run counts once",
                    episode.episode_id
                ),
            });
        }
        let mut steps = Vec::new();
        for r in &episode.rows {
            let (Some(name), Some(probability)) = (&r.sub_policy, r.selection_probability) else {
                continue;
            };
            let source = sources
                .iter()
                .position(|s| s == name)
                .ok_or_else(|| Error::Mismatch {
                    path: path.clone(),
                    reason: format!(
                        "step {} names source `{name}`, which the bundle does not have ({})",
                        r.step_index,
                        sources.join(", ")
                    ),
                })?;
            steps.push(DwlStep {
                source,
                probability,
            });
        }
        let (Some(first), Some(last)) = (episode.rows.first(), episode.rows.last()) else {
            continue;
        };
        let (completion, mean_speed_mps) = match &episode.track {
            Some(track) => track_outcome(task_impl.as_ref(), track, &episode.rows, &path)?,
            None => {
                let goal = episode.goal().ok_or_else(|| {
                    Error::bad(
                        &path,
                        format!(
                            "episode {} has neither a goal nor a track: its completion is unknown",
                            episode.episode_id
                        ),
                    )
                })?;
                let completion = goal_completion(
                    [first.pose[0], first.pose[1]],
                    [last.pose[0], last.pose[1]],
                    [goal[0], goal[1]],
                );
                let mean_speed_mps = episode.rows.iter().map(|r| r.v_mps.abs()).sum::<f64>()
                    / episode.rows.len() as f64;
                (completion, mean_speed_mps)
            }
        };
        let update = selector
            .update(&steps, completion, mean_speed_mps)
            .map_err(|e| Error::policy(&path, "DWL update", e))?;
        updates.push(DwlHistoryEntry {
            log: ProvenanceEntry {
                name: file_name(&path),
                sha256: sha,
            },
            episode_id: episode.episode_id,
            completion,
            mean_speed_mps,
            update,
            log_weights: selector.log_weights.clone(),
        });
    }
    drop(scratch);
    if updates.is_empty() {
        let names: Vec<String> = logs.iter().map(|l| l.display().to_string()).collect();
        return Err(Error::bad(
            &logs[0],
            format!(
                "none of the {} log(s) given ({}) holds an execution episode: nothing to \
                 update the weights from",
                logs.len(),
                names.join(", ")
            ),
        ));
    }
    bundle
        .policy
        .set_dwl(selector)
        .map_err(|e| Error::policy(bundle_path, "DWL weights", e))?;
    bundle.info.provenance.push(ProvenanceEntry {
        name: format!("dwl_update_of:{}", file_name(bundle_path)),
        sha256: sha256_file(bundle_path)?,
    });
    bundle.info.dwl_history.extend(updates.iter().cloned());
    let bytes = bundle
        .policy
        .to_bundle_bytes(&bundle.info)
        .map_err(|e| Error::policy(out, "writing the bundle", e))?;
    write_atomically(out, &bytes)?;
    Ok(DwlUpdateReport {
        out: out.to_path_buf(),
        sha256: sha256_bytes(&bytes),
        sources,
        log_weights_before: before,
        updates,
    })
}

impl std::fmt::Display for DwlUpdateReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "bundle {} ({} updates)",
            self.out.display(),
            self.updates.len()
        )?;
        for u in &self.updates {
            writeln!(
                f,
                "  {} episode {}: completion {:.3}, mean speed {:.3} m/s, reward {:+.4}",
                u.log.name, u.episode_id, u.completion, u.mean_speed_mps, u.update.reward
            )?;
        }
        let last = self
            .updates
            .last()
            .map_or(&self.log_weights_before, |u| &u.log_weights);
        for (i, name) in self.sources.iter().enumerate() {
            writeln!(
                f,
                "  {name}: ln w {:+.4} -> {:+.4}",
                self.log_weights_before.get(i).copied().unwrap_or(0.0),
                last.get(i).copied().unwrap_or(0.0)
            )?;
        }
        writeln!(f, "  sha256 {}", self.sha256)
    }
}

/// What a `dwl variant` bundle is made of (thesis Table 7.2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DwlVariant {
    /// All the sources, with equal weights ("All Equal").
    Equal,
    /// One source's data alone ("Source Demo", "Source FeedbackP", ...).
    Source(String),
}

impl DwlVariant {
    /// The variant `label` names (`equal` or `source:NAME`), if any.
    pub fn parse(label: &str) -> Option<Self> {
        match label {
            "equal" => Some(Self::Equal),
            v => v
                .strip_prefix("source:")
                .filter(|n| !n.is_empty())
                .map(|n| Self::Source(n.to_owned())),
        }
    }

    /// `equal`, or `source:NAME` (what [`DwlVariant::parse`] reads).
    pub fn label(&self) -> String {
        match self {
            Self::Equal => "equal".to_owned(),
            Self::Source(name) => format!("source:{name}"),
        }
    }
}

/// Writes the Table 7.2 `variant` of the `dwl` bundle at `bundle_path` to
/// `out`: the same sub-policies (same data, fits and support) with the
/// weights made equal, or one source's sub-policy alone. The new bundle's
/// provenance names the bundle it came from; it has no weight history (its
/// weights are not what those updates learned).
pub fn dwl_variant(bundle_path: &Path, variant: &DwlVariant, out: &Path) -> Result<PathBuf, Error> {
    check_output(out, &[bundle_path])?;
    let bundle = read_bundle(bundle_path)?;
    let kind = bundle.policy.kind();
    if kind != PolicyKind::Dwl {
        return Err(Error::bad(
            bundle_path,
            format!("a `{kind}` bundle has no sources: `lfd dwl variant` takes a `dwl` bundle"),
        ));
    }
    let mut info = bundle.info;
    let policy = match variant {
        DwlVariant::Equal => {
            let mut policy = bundle.policy;
            let Selector::Dwl(mut selector) = policy.selector().clone() else {
                return Err(Error::bad(
                    bundle_path,
                    "a `dwl` bundle without a DWL selector",
                ));
            };
            selector.log_weights.iter_mut().for_each(|w| *w = 0.0);
            policy
                .set_dwl(selector)
                .map_err(|e| Error::policy(bundle_path, "DWL weights", e))?;
            policy
        }
        DwlVariant::Source(name) => bundle
            .policy
            .dwl_source_alone(name)
            .map_err(|e| Error::policy(bundle_path, "taking one source", e))?,
    };
    info.dwl_history.clear();
    info.provenance.push(ProvenanceEntry {
        name: format!("dwl_{}_of:{}", variant.label(), file_name(bundle_path)),
        sha256: sha256_file(bundle_path)?,
    });
    let bytes = policy
        .to_bundle_bytes(&info)
        .map_err(|e| Error::policy(out, "writing the bundle", e))?;
    write_atomically(out, &bytes)?;
    Ok(out.to_path_buf())
}
