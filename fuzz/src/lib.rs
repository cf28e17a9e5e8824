//! Entry points of the fuzz targets that call crates other than `lfd-log`
//! (whose entry points live in `lfd_log::fuzzing`). Each takes the fuzzer's
//! bytes, calls a public parser, and panics only where a property of the
//! parser's own documentation fails; a parser's panic, a hang or an
//! unbounded allocation is what the fuzzer reports.

use lfd_feedback::{AnnotationFile, OperatorSet};
use lfd_policy::PolicyBundle;
use lfd_task::{TASK_NAMES, Task, task_by_name};
use sha2::{Digest, Sha256};

/// Every task this build knows (the specs and checks the parsers run against).
fn tasks() -> Vec<Box<dyn Task>> {
    TASK_NAMES
        .iter()
        .filter_map(|name| task_by_name(name).ok())
        .collect()
}

/// Annotation files: `AnnotationFile::parse` on the bytes as text. A file
/// that parses writes a canonical form that parses back to an equal
/// annotation with the same content hash (`Annotation::to_toml`'s promise).
pub fn annotation(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(parsed) = AnnotationFile::parse("fuzz.toml", text) else {
        return;
    };
    let canonical = parsed.annotation().to_toml();
    let again = match AnnotationFile::parse("canonical.toml", &canonical) {
        Ok(again) => again,
        Err(e) => panic!("canonical form of a valid annotation is refused: {e}\n{canonical}"),
    };
    assert_eq!(again.annotation(), parsed.annotation(), "{canonical}");
    assert_eq!(again.content_sha256(), parsed.content_sha256());
}

/// Operator-set files: `OperatorSet::parse` on the bytes as text, against
/// the action spec of every task. Every operator of a set that compiles is
/// then applied, with each of its parameters, to a short executed segment:
/// the corrected actions are as many as the executed ones, finite and
/// within the spec's limits (`constrain_action`).
pub fn operator_set(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for task in tasks() {
        let spec = task.action_spec();
        let Ok(set) = OperatorSet::parse("fuzz.toml", text, &spec) else {
            continue;
        };
        let executed: Vec<Vec<f64>> = (0..7)
            .map(|i| {
                spec.dims
                    .iter()
                    .map(|d| d.min + (d.max - d.min) * f64::from(i) / 6.0)
                    .collect()
            })
            .collect();
        for op in set.all() {
            let params: Vec<Option<&str>> = if op.params.is_empty() {
                vec![None]
            } else {
                op.params.iter().map(|p| Some(p.as_str())).collect()
            };
            for param in params {
                let Ok(corrected) = set.correct_actions(&op.name, param, &executed) else {
                    continue;
                };
                assert_eq!(corrected.len(), executed.len(), "operator {}", op.name);
                for action in &corrected {
                    assert_eq!(action.len(), spec.len(), "operator {}", op.name);
                    for (v, d) in action.iter().zip(&spec.dims) {
                        assert!(
                            v.is_finite() && d.min <= *v && *v <= d.max,
                            "operator {} {param:?} gave {v} for {} outside [{}, {}]",
                            op.name,
                            d.name,
                            d.min,
                            d.max
                        );
                    }
                }
            }
        }
    }
}

/// Policy bundles: the bytes are a bundle without its trailing SHA-256,
/// which the target appends (so that mutations reach the manifest and the
/// arrays instead of stopping at the checksum), then `PolicyBundle::inspect`,
/// `manifest_json` and `from_bytes` against every task, with and without a
/// robot profile. The raw bytes, checksum unfixed, are read too.
pub fn bundle(data: &[u8]) {
    let mut sealed = Vec::with_capacity(data.len() + 32);
    sealed.extend_from_slice(data);
    sealed.extend_from_slice(&Sha256::digest(data));
    let _ = PolicyBundle::inspect(data);
    let inspected = PolicyBundle::inspect(&sealed);
    let manifest = PolicyBundle::manifest_json(&sealed);
    assert!(
        inspected.is_err() || manifest.is_ok(),
        "a bundle inspect reads has a manifest manifest_json refuses"
    );
    for task in tasks() {
        for robot_profile in [None, Some("rmp200")] {
            let check = lfd_policy::BundleCheck {
                task: task.as_ref(),
                robot_profile,
            };
            let _ = PolicyBundle::from_bytes(&sealed, &check);
        }
    }
}

/// Track files: `Track::parse` on the bytes as text never panics; a track
/// it accepts has a finite length, borders of one point per centreline
/// point, and finite projections of points on and beside its centreline.
pub fn track_file(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(track) = lfd_track::Track::parse("fuzz.toml", text) else {
        return;
    };
    let _ = track.check_robot("fuzz.toml", lfd_track::THESIS_ROBOT_RADIUS_M);
    assert!(track.length_m().is_finite() && track.length_m() > 0.0);
    let (left, right) = track.borders_m();
    assert_eq!(left.len(), track.centreline_m().len());
    assert_eq!(right.len(), track.centreline_m().len());
    for p in track.centreline_m().iter().chain(&left).take(64) {
        let q = track.project(*p).expect("a finite point projects");
        assert!(q.progress_m.is_finite() && q.lateral_m.is_finite(), "{q:?}");
        assert!(q.segment < track.segment_count());
    }
    let _ = track.to_toml("fuzz");
}
