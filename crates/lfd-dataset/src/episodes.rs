//! A steps dataset's rows grouped by episode, the way every reader of
//! executions needs them (`lfd apply`, `lfd review`): one [`EpisodeRows`] per
//! (log, episode) pair, in row order, named by the log's SHA-256 from the
//! manifest (what annotations name an execution by), with what the manifest
//! says of the policy that ran it (the `lfd.run` policy summary and draw
//! seed, for routing feedback by policy kind) and of what it was about (a
//! trajectory-following log's reference path, a racetrack log's track).

use std::collections::BTreeMap;
use std::sync::Arc;

use crate::{Manifest, StepRecord};

/// One episode's rows of a steps dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeRows {
    /// The SHA-256 of the episode's log (lowercase hex, from the manifest).
    pub log_sha256: String,
    /// The episode id within that log.
    pub episode_id: u64,
    /// `demonstration` or `execution`.
    pub kind: String,
    /// The policy summary of the episode's log (`lfd_policy::PolicySummary`
    /// as JSON, from the manifest's `inputs[].policy`); `None` for
    /// demonstrations and logs that do not record it.
    pub policy: Option<serde_json::Value>,
    /// The log's `selection_seed`, if recorded.
    pub selection_seed: Option<u64>,
    /// The log's reference path (trajectory following; the manifest's
    /// `inputs[].trajectory`, checked when the dataset was converted).
    pub trajectory: Option<lfd_task::Trajectory>,
    /// The log's track (racetracks; the manifest's `inputs[].track`,
    /// checked when the dataset was converted), parsed once per log and
    /// shared by its episodes: what `lfd_task::TaskContext::track` takes.
    pub track: Option<Arc<lfd_track::Track>>,
    /// Its rows, in dataset order.
    pub rows: Vec<StepRecord>,
}

impl EpisodeRows {
    /// The episode's goal (`[x_m, y_m, theta_rad]`), from the first row that
    /// has one.
    pub fn goal(&self) -> Option<[f64; 3]> {
        self.rows.iter().find_map(|r| r.goal)
    }

    /// The policy kind its log records (`policy.kind`: `lwr`, `bc`, `fps`,
    /// `dwl`), if any.
    pub fn policy_kind(&self) -> Option<&str> {
        self.policy
            .as_ref()
            .and_then(|p| p.get("kind"))
            .and_then(serde_json::Value::as_str)
    }
}

/// The rows of a dataset grouped by episode, in the order episodes first
/// appear. The error names a row whose `log_index` the manifest does not
/// have, or the log whose reference path or track does not parse (a
/// damaged or hand-edited dataset); callers add the dataset's name.
pub fn episode_rows(
    manifest: &Manifest,
    rows: Vec<StepRecord>,
) -> Result<Vec<EpisodeRows>, String> {
    let mut out: Vec<EpisodeRows> = Vec::new();
    let mut index: BTreeMap<(i32, i64), usize> = BTreeMap::new();
    // Each log's track, parsed at its first episode.
    let mut tracks: BTreeMap<i32, Option<Arc<lfd_track::Track>>> = BTreeMap::new();
    for row in rows {
        let key = (row.log_index, row.episode_id);
        let i = match index.get(&key) {
            Some(&i) => i,
            None => {
                let log = usize::try_from(row.log_index)
                    .ok()
                    .and_then(|i| manifest.inputs.get(i))
                    .ok_or_else(|| {
                        format!(
                            "a row names log_index {} not in the manifest",
                            row.log_index
                        )
                    })?;
                let track = match tracks.get(&row.log_index) {
                    Some(t) => t.clone(),
                    None => {
                        let t = match &log.track {
                            Some(text) => Some(parsed_track(text).map_err(|e| {
                                format!("log {}: the manifest's `track`: {e}", log.name)
                            })?),
                            None => None,
                        };
                        tracks.insert(row.log_index, t.clone());
                        t
                    }
                };
                out.push(EpisodeRows {
                    log_sha256: log.sha256.to_ascii_lowercase(),
                    episode_id: u64::try_from(row.episode_id).unwrap_or(0),
                    kind: row.episode_kind.clone(),
                    policy: log.policy.clone(),
                    selection_seed: log.selection_seed,
                    trajectory: match &log.trajectory {
                        Some(text) => Some(
                            lfd_task::Trajectory::from_waypoints_text(text)
                                .map_err(|e| format!("log {}: {e}", log.name))?,
                        ),
                        None => None,
                    },
                    track,
                    rows: Vec::new(),
                });
                index.insert(key, out.len() - 1);
                out.len() - 1
            }
        };
        out[i].rows.push(row);
    }
    Ok(out)
}

/// A manifest's track text parsed, shared: the tracks parsed last are
/// kept (by text), since a study reads the same track in every dataset it
/// applies, and checking a track's geometry is quadratic in its points.
fn parsed_track(text: &str) -> Result<Arc<lfd_track::Track>, lfd_track::Error> {
    const KEEP: usize = 8;
    static RECENT: std::sync::Mutex<Vec<(String, Arc<lfd_track::Track>)>> =
        std::sync::Mutex::new(Vec::new());
    if let Ok(recent) = RECENT.lock()
        && let Some((_, t)) = recent.iter().find(|(k, _)| k == text)
    {
        return Ok(Arc::clone(t));
    }
    let t = Arc::new(lfd_track::Track::parse(crate::TRACK_METADATA_KEY, text)?);
    if let Ok(mut recent) = RECENT.lock() {
        if recent.len() >= KEEP {
            recent.remove(0);
        }
        recent.push((text.to_owned(), Arc::clone(&t)));
    }
    Ok(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fixture_execution_groups_into_its_episodes_in_order() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../fixtures/datasets/exec-positioning.parquet");
        let (manifest, rows) = crate::read_steps(&path).expect("fixture reads");
        let n = rows.len();
        let episodes = episode_rows(&manifest, rows).expect("groups");
        assert!(!episodes.is_empty());
        assert_eq!(episodes.iter().map(|e| e.rows.len()).sum::<usize>(), n);
        for e in &episodes {
            assert_eq!(e.log_sha256, manifest.inputs[0].sha256.to_ascii_lowercase());
            assert_eq!(e.kind, "execution");
            assert!(e.goal().is_some());
            assert!(e.rows.windows(2).all(|w| w[0].step_index < w[1].step_index));
        }
        let (manifest, mut rows) = crate::read_steps(&path).expect("fixture reads");
        rows[0].log_index = 7;
        let e = episode_rows(&manifest, rows).expect_err("bad index");
        assert!(e.contains("log_index 7"), "{e}");
    }
}
