//! Policy kinds in the offline half: which feedback each kind uses, which
//! sub-policy dataset each training point belongs to, how each kind is
//! fitted, and how a fit becomes that kind's [`Policy`].
//!
//! | kind  | uses                          | sub-policy datasets                              |
//! |-------|-------------------------------|--------------------------------------------------|
//! | `lwr` | corrections, positive credit  | one: every point                                 |
//! | `bc`  | critiques                     | one: every point, with its critique scale `m`    |
//! | `fps` | corrections, positive credit  | one per primitive, one `feedback:<primitive>` per primitive with routed points |
//! | `dwl` | corrections, positive credit  | one per source: `demo`, `feedback_p`, `feedback_c` |
//!
//! Where the points go (thesis 3.1, 6.1.3.2, 7.1; ALGORITHMS sections 5, 8,
//! 9): a critique raises `m` of the points that predicted the critiqued
//! steps (`bc`, applied by [`lfd_feedback::FeedbackSession`]); an `fps`
//! feedback point goes to the dataset of the sub-policy that predicted its
//! step, or to that primitive's feedback dataset when the prediction was
//! weakly supported (`l >= mu + 5 sigma`; [`lfd_feedback::FpsRouter`]),
//! recorded in the training set's `sub_policy` column; a demonstration goes
//! to its primitive (the `--primitive` label `lfd-record` wrote); a `dwl`
//! point goes to its source, which its source kind already says.

use std::path::Path;

use lfd_feedback::{AnnotationFile, DwlSource, FPS_FEEDBACK_PREFIX};
use lfd_policy::{
    BcPolicy, Dataset, DwlParams, DwlSelector, FpsSelector, LwrPolicy, PointMeta, Policy,
    PolicyKind, Selector, SubPolicy, SubPolicyRole,
};
use lfd_task::Task;

use crate::Error;
use crate::fit::FitReport;
use crate::trainset::{PointOrigin, TrainingSet};

/// Name of the one sub-policy of an `lwr` policy.
pub const LWR_SUB_POLICY: &str = "lwr";
/// Name of the one sub-policy of a `bc` policy.
pub const BC_SUB_POLICY: &str = "bc";
/// Folds of the cross-validation that tunes FPS's selection bandwidth
/// (thesis 6.1.3.1, line 1400: 10-fold).
pub const FPS_SELECTION_FOLDS: usize = 10;
/// A sub-policy with fewer points than this takes the bandwidth of the
/// whole training set instead of its own LOOCV (project choice: LOOCV on a
/// handful of points picks noise).
pub const SUB_POLICY_LOOCV_MIN_POINTS: usize = 10;
/// DWL's selection bandwidth `h` in `p_i ~ w_i exp(-l_i^2 / h^2)`, in the
/// kernel's scaled units: 1, the thesis's `exp(-l_i^2)` (7.1.2.1;
/// ALGORITHMS section 9).
pub const DEFAULT_DWL_SELECTION_BANDWIDTH: f64 = 1.0;

fn kinds_text(kinds: &[PolicyKind]) -> String {
    kinds
        .iter()
        .map(|k| format!("`{k}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Refuses an annotation with an item that the execution's policy kind, or
/// the kind the training set is for, cannot use: the error names the file,
/// the item's line and index, and the kinds that would use it.
pub fn check_annotation_kinds(
    file: &AnnotationFile,
    shown: &str,
    execution_kind: PolicyKind,
    set_kind: PolicyKind,
) -> Result<(), Error> {
    for (i, item) in file.annotation().items.iter().enumerate() {
        let users = item.feedback.policy_kinds();
        let what = item.feedback.kind_name();
        let refused = if !users.contains(&execution_kind) {
            Some(format!(
                "item {i} is a {what} on an execution of a `{execution_kind}` policy, which \
                 does not use it ({what}s are used by {})",
                kinds_text(&users)
            ))
        } else if !users.contains(&set_kind) {
            Some(format!(
                "item {i} is a {what}, but this training set is for a `{set_kind}` policy, \
                 which does not use it ({what}s are used by {}; see `lfd apply --policy`)",
                kinds_text(&users)
            ))
        } else {
            None
        };
        if let Some(reason) = refused {
            return Err(Error::AnnotationTarget {
                at: format!("{shown}:{}", file.item_line(i)),
                reason,
            });
        }
    }
    Ok(())
}

/// The sub-policy dataset a point of a training set of `kind` belongs to
/// (`None` for the one-dataset kinds), or why it has none.
pub fn sub_policy_of(
    kind: PolicyKind,
    meta: &PointMeta,
    origin: &PointOrigin,
) -> Result<Option<String>, String> {
    match kind {
        PolicyKind::Lwr | PolicyKind::Bc => Ok(None),
        PolicyKind::Dwl => Ok(Some(
            DwlSource::of(meta.source, &meta.teacher, false).name(),
        )),
        PolicyKind::Fps => match (&origin.sub_policy, &meta.primitive) {
            (Some(s), _) => Ok(Some(s.clone())),
            (None, Some(p)) => Ok(Some(p.clone())),
            (None, None) => Err(format!(
                "point {} ({}, log {} episode {} step {}) has no primitive label: an `fps` \
                 policy needs one on every demonstration (`lfd-record --primitive NAME`)",
                meta.id,
                meta.source.as_str(),
                &origin.log_sha256[..origin.log_sha256.len().min(12)],
                origin.episode_id,
                origin.step_index
            )),
        },
    }
}

/// One sub-policy dataset of a training set.
#[derive(Debug, Clone)]
pub struct Part {
    /// Sub-policy name.
    pub name: String,
    /// Role in the policy.
    pub role: SubPolicyRole,
    /// Its points, in training-set order.
    pub dataset: Dataset,
    /// Their indices in the training set.
    pub members: Vec<usize>,
}

/// Splits a training set into the sub-policy datasets of `kind`, in the
/// policy's order: `lwr`/`bc` one; `fps` the primitives in order of first
/// appearance, then the feedback datasets in their primitives' order; `dwl`
/// `demo`, `feedback_p`, `feedback_c` (those with points).
pub fn partition(set: &TrainingSet, kind: PolicyKind, path: &Path) -> Result<Vec<Part>, Error> {
    let d = &set.dataset;
    if !matches!(kind, PolicyKind::Fps | PolicyKind::Dwl) {
        let name = if kind == PolicyKind::Bc {
            BC_SUB_POLICY
        } else {
            LWR_SUB_POLICY
        };
        return Ok(vec![Part {
            name: name.to_owned(),
            role: SubPolicyRole::Single,
            dataset: d.clone(),
            members: (0..d.len()).collect(),
        }]);
    }
    let mut names: Vec<String> = Vec::with_capacity(d.len());
    for (i, origin) in set.origins.iter().enumerate() {
        let name = sub_policy_of(kind, d.meta(i), origin)
            .map_err(|reason| Error::bad(path, reason))?
            .unwrap_or_default();
        names.push(name);
    }
    let mut order: Vec<String> = Vec::new();
    match kind {
        PolicyKind::Dwl => {
            for s in [
                DwlSource::Demonstration { teacher: None },
                DwlSource::PositiveCredit,
                DwlSource::Correction,
            ] {
                let n = s.name();
                if names.contains(&n) {
                    order.push(n);
                }
            }
        }
        _ => {
            for n in &names {
                if !n.starts_with(FPS_FEEDBACK_PREFIX) && !order.contains(n) {
                    order.push(n.clone());
                }
            }
            let primitives = order.clone();
            for n in &names {
                if let Some(p) = n.strip_prefix(FPS_FEEDBACK_PREFIX)
                    && !primitives.iter().any(|q| q == p)
                {
                    return Err(Error::bad(
                        path,
                        format!(
                            "feedback dataset `{n}` has no primitive `{p}`: no \
                             demonstration is labelled with it"
                        ),
                    ));
                }
            }
            for p in &primitives {
                let f = format!("{FPS_FEEDBACK_PREFIX}{p}");
                if names.contains(&f) {
                    order.push(f);
                }
            }
        }
    }
    let mut parts = Vec::with_capacity(order.len());
    for name in &order {
        let dataset = filter_by_name(d, &names, name);
        let members = (0..names.len()).filter(|&i| names[i] == *name).collect();
        parts.push(Part {
            name: name.clone(),
            role: SubPolicyRole::Source,
            dataset,
            members,
        });
    }
    if kind == PolicyKind::Fps {
        let index_of = |n: &str| order.iter().position(|o| o == n);
        for part in &mut parts {
            let name = part.name.clone();
            part.role = match name.strip_prefix(FPS_FEEDBACK_PREFIX) {
                Some(p) => SubPolicyRole::Feedback {
                    primitive: index_of(p).unwrap_or(0),
                },
                None => SubPolicyRole::Primitive {
                    feedback: index_of(&format!("{FPS_FEEDBACK_PREFIX}{name}")),
                },
            };
        }
    }
    Ok(parts)
}

fn filter_by_name(d: &Dataset, names: &[String], name: &str) -> Dataset {
    let mut i = 0usize;
    d.filter(|_| {
        let keep = names[i] == name;
        i += 1;
        keep
    })
}

/// The policy a fit report describes, built on its training set.
pub fn policy_from_fit(
    set: &TrainingSet,
    fit: &FitReport,
    task: &dyn Task,
    train_path: &Path,
    fit_path: &Path,
) -> Result<Policy, Error> {
    let kind = fit.policy;
    let parts = partition(set, kind, train_path)?;
    let policy_err = |what: &'static str| move |e| Error::policy(fit_path, what, e);
    let mut subs = Vec::with_capacity(parts.len());
    for part in parts {
        let sub = match kind {
            PolicyKind::Bc => SubPolicy::bc(
                &part.name,
                part.role,
                BcPolicy::fit_with_scales(part.dataset, fit.scales.clone())
                    .map_err(policy_err("fitting the policy"))?,
            ),
            PolicyKind::Lwr => SubPolicy::lwr(
                &part.name,
                part.role,
                LwrPolicy::fit_with_scales(part.dataset, fit.scales.clone(), fit.bandwidth)
                    .map_err(policy_err("fitting the policy"))?,
            ),
            PolicyKind::Fps | PolicyKind::Dwl => {
                let bandwidth = fit
                    .sub_policies
                    .iter()
                    .find(|s| s.name == part.name)
                    .map(|s| s.bandwidth)
                    .ok_or_else(|| Error::Mismatch {
                        path: fit_path.to_path_buf(),
                        reason: format!(
                            "the fit has no sub-policy `{}`, which the training set has: run \
                             `lfd fit` on it again",
                            part.name
                        ),
                    })?;
                SubPolicy::lwr(
                    &part.name,
                    part.role,
                    LwrPolicy::fit_with_scales(part.dataset, fit.scales.clone(), bandwidth)
                        .map_err(policy_err("fitting a sub-policy"))?,
                )
            }
        };
        subs.push(sub);
    }
    let selector = match kind {
        PolicyKind::Lwr | PolicyKind::Bc => Selector::Single,
        PolicyKind::Fps => {
            let h = fit
                .fps_selection
                .as_ref()
                .map(|t| t.best_bandwidth)
                .ok_or_else(|| {
                    Error::bad(fit_path, "an `fps` fit without a selection bandwidth")
                })?;
            Selector::Fps(FpsSelector::new(h).map_err(policy_err("FPS selection"))?)
        }
        PolicyKind::Dwl => {
            let params = fit
                .dwl
                .unwrap_or(DwlParams::new(DEFAULT_DWL_SELECTION_BANDWIDTH));
            Selector::Dwl(
                DwlSelector::new(subs.len(), params).map_err(policy_err("DWL selection"))?,
            )
        }
    };
    Policy::new(task, subs, selector)
        .map_err(|e| Error::policy(train_path, "building the policy", e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use lfd_policy::SourceKind;

    fn origin(sub_policy: Option<&str>) -> PointOrigin {
        PointOrigin {
            log_sha256: "ab".repeat(32),
            episode_id: 3,
            step_index: 17,
            annotation: None,
            sub_policy: sub_policy.map(str::to_owned),
        }
    }

    #[test]
    fn each_kind_puts_a_point_in_its_dataset_and_fps_needs_a_primitive() {
        let demo = PointMeta::new(1, SourceKind::Demonstration, "ann");
        let labelled = demo.clone().with_primitive("left");
        let credit = PointMeta::new(2, SourceKind::PositiveCredit, "bob");
        let fix = PointMeta::new(3, SourceKind::Correction, "bob");
        assert_eq!(
            sub_policy_of(PolicyKind::Lwr, &demo, &origin(None)),
            Ok(None)
        );
        assert_eq!(sub_policy_of(PolicyKind::Bc, &fix, &origin(None)), Ok(None));
        assert_eq!(
            sub_policy_of(PolicyKind::Dwl, &demo, &origin(None)),
            Ok(Some("demo".into()))
        );
        assert_eq!(
            sub_policy_of(PolicyKind::Dwl, &credit, &origin(None)),
            Ok(Some("feedback_p".into()))
        );
        assert_eq!(
            sub_policy_of(PolicyKind::Dwl, &fix, &origin(Some("feedback:left"))),
            Ok(Some("feedback_c".into()))
        );
        assert_eq!(
            sub_policy_of(PolicyKind::Fps, &labelled, &origin(None)),
            Ok(Some("left".into()))
        );
        assert_eq!(
            sub_policy_of(PolicyKind::Fps, &fix, &origin(Some("feedback:left"))),
            Ok(Some("feedback:left".into()))
        );
        let err = sub_policy_of(PolicyKind::Fps, &demo, &origin(None)).expect_err("unlabelled");
        assert!(
            err.contains("no primitive label") && err.contains("episode 3 step 17"),
            "{err}"
        );
    }
}
