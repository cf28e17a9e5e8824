//! The policy kind a review is of, and what each kind does with feedback:
//! which feedback the page offers, the one line it shows for each, and the
//! refusal of an item the kind cannot use (so a saved annotation file never
//! holds one).
//!
//! Where the kind comes from, first found wins: the execution log's
//! `lfd.run` metadata `policy` (a `lfd_policy::PolicySummary`, carried into
//! steps datasets as the manifest's `inputs[].policy`), then the bundle
//! (given with `--bundle`, or attached to the log), else `lwr` (logs from
//! before policy kinds ran the one LWR policy).

use lfd_feedback::Feedback;
use lfd_policy::{PolicyKind, PolicySummary, SubPolicyRole};
use serde::Serialize;

/// Where the review's policy kind was read.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum KindSource {
    /// The log's `lfd.run` `policy` summary (directly, or through the
    /// dataset manifest).
    Log,
    /// The bundle given or attached (the log records no policy).
    Bundle,
    /// Neither: the kind every log had before policy kinds.
    Default,
}

/// One sub-policy (or DWL source) as the page's colour key shows it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct SubPolicyKey {
    /// The name `/policy/step` records in `sub_policy`.
    pub name: String,
    /// What it is: `primitive`, `feedback`, `source` or `single`; empty for
    /// a name the steps use but the policy does not list.
    pub role: String,
}

/// The reviewed execution's policy, in the page's words.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyView {
    /// The kind.
    pub kind: PolicyKind,
    /// Where it was read.
    pub source: KindSource,
    /// One sentence: the kind, where from, and its sub-policies.
    pub description: String,
    /// Colour key: the policy's sub-policies in its order, then any other
    /// name the steps use.
    pub sub_policies: Vec<SubPolicyKey>,
    /// The summary, when the log or the bundle gave one.
    #[serde(skip)]
    pub summary: Option<PolicySummary>,
}

fn role_name(role: &SubPolicyRole) -> &'static str {
    match role {
        SubPolicyRole::Single => "single",
        SubPolicyRole::Primitive { .. } => "primitive",
        SubPolicyRole::Feedback { .. } => "feedback",
        SubPolicyRole::Source => "source",
    }
}

impl PolicyView {
    /// The view of `kind` from `source`, with the summary's sub-policies
    /// followed by any other name in `step_names` (in order of first use).
    pub fn new(
        kind: PolicyKind,
        source: KindSource,
        summary: Option<PolicySummary>,
        step_names: &[String],
    ) -> Self {
        let mut sub_policies: Vec<SubPolicyKey> = summary
            .iter()
            .flat_map(|s| &s.sub_policies)
            .map(|s| SubPolicyKey {
                name: s.name.clone(),
                role: role_name(&s.role).to_owned(),
            })
            .collect();
        for n in step_names {
            if !sub_policies.iter().any(|k| &k.name == n) {
                sub_policies.push(SubPolicyKey {
                    name: n.clone(),
                    role: String::new(),
                });
            }
        }
        let from = match source {
            KindSource::Log => "as the log's lfd.run record says",
            KindSource::Bundle => "from the bundle (the log records no policy)",
            KindSource::Default => {
                "assumed: neither the log nor a bundle says (logs from before policy kinds ran \
                 one LWR policy)"
            }
        };
        let what = match kind {
            PolicyKind::Lwr => "one LWR policy (A-OPI)",
            PolicyKind::Bc => "critique-scaled 1-NN (binary critiquing)",
            PolicyKind::Fps => "sub-policies per primitive and their feedback sub-policies (FPS)",
            PolicyKind::Dwl => "one LWR sub-policy per data source, sampled by weight (DWL)",
        };
        let names: Vec<&str> = sub_policies.iter().map(|k| k.name.as_str()).collect();
        let mut description = format!("Policy kind {kind}: {what}, {from}.");
        if !names.is_empty() {
            let label = if kind == PolicyKind::Dwl {
                "Sources"
            } else {
                "Sub-policies"
            };
            description.push_str(&format!(" {label}: {}.", names.join(", ")));
        }
        Self {
            kind,
            source,
            description,
            sub_policies,
            summary,
        }
    }
}

/// One kind of feedback the page offers.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct FeedbackOffer {
    /// `operator` (a correction by advice-operator), `credit` or `critique`,
    /// as items spell it.
    pub feedback: &'static str,
    /// Its name on the page.
    pub label: &'static str,
    /// What it will do to a policy of this kind, in one line.
    pub description: &'static str,
}

/// The feedback a policy of `kind` uses, in the page's order, each with
/// what it will do.
pub fn offered(kind: PolicyKind) -> Vec<FeedbackOffer> {
    let offer = |feedback, label, description| FeedbackOffer {
        feedback,
        label,
        description,
    };
    match kind {
        PolicyKind::Lwr => vec![
            offer(
                "operator",
                "Corrections (advice-operators)",
                "adds the corrected points to the dataset: the policy predicts from them next time",
            ),
            offer(
                "credit",
                "Credit: good",
                "adds these steps' points to the dataset unchanged (positive credit)",
            ),
        ],
        PolicyKind::Bc => vec![offer(
            "critique",
            "Critique: bad",
            "raises the critique scale m of the points that predicted these steps; they predict \
             less next time",
        )],
        PolicyKind::Fps => vec![
            offer(
                "operator",
                "Corrections (advice-operators)",
                "the corrected points go to the dataset of the sub-policy that predicted each \
                 step, or its feedback dataset when weakly supported (mu + 5 sigma)",
            ),
            offer(
                "credit",
                "Credit: good",
                "these steps' points go to the dataset of the sub-policy that predicted each \
                 step, or its feedback dataset when weakly supported (mu + 5 sigma)",
            ),
        ],
        PolicyKind::Dwl => vec![
            offer(
                "operator",
                "Corrections (advice-operators)",
                "the corrected points go to their own source dataset, feedback_c (its weight \
                 is learned from the runs' rewards)",
            ),
            offer(
                "credit",
                "Credit: good",
                "these steps' points go to their own source dataset, feedback_p (its weight is \
                 learned from the runs' rewards)",
            ),
        ],
    }
}

/// Why a policy of `kind` cannot use this feedback, or `None` when it can.
pub fn refusal(kind: PolicyKind, feedback: &Feedback) -> Option<String> {
    let users = feedback.policy_kinds();
    if users.contains(&kind) {
        return None;
    }
    let what = match feedback {
        Feedback::Critique => "a critique",
        Feedback::Credit => "positive credit",
        Feedback::Operator { .. } => "a correction (advice-operator)",
    };
    let users: Vec<String> = users.iter().map(|k| format!("`{k}`")).collect();
    Some(format!(
        "{what} is not used by this execution's `{kind}` policy (used by {} policies only)",
        users.join(", ")
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_offers_exactly_the_feedback_it_uses() {
        let operator = Feedback::Operator {
            name: "x".into(),
            param: None,
        };
        for kind in PolicyKind::ALL {
            let offered: Vec<&str> = offered(kind).iter().map(|o| o.feedback).collect();
            for (name, fb) in [
                ("critique", Feedback::Critique),
                ("credit", Feedback::Credit),
                ("operator", operator.clone()),
            ] {
                assert_eq!(
                    offered.contains(&name),
                    refusal(kind, &fb).is_none(),
                    "{kind} {name}"
                );
            }
        }
        assert_eq!(
            offered(PolicyKind::Bc)
                .iter()
                .map(|o| o.feedback)
                .collect::<Vec<_>>(),
            ["critique"]
        );
        let e = refusal(PolicyKind::Lwr, &Feedback::Critique).expect("refused");
        assert!(e.contains("`lwr`") && e.contains("used by `bc`"), "{e}");
        let e = refusal(PolicyKind::Bc, &operator).expect("refused");
        assert!(e.contains("`lwr`, `fps`, `dwl`"), "{e}");
    }

    #[test]
    fn the_colour_key_lists_the_policy_then_other_step_names() {
        let v = PolicyView::new(
            PolicyKind::Dwl,
            KindSource::Default,
            None,
            &["demo".to_owned(), "feedback_c".to_owned()],
        );
        assert_eq!(
            v.sub_policies
                .iter()
                .map(|k| k.name.as_str())
                .collect::<Vec<_>>(),
            ["demo", "feedback_c"]
        );
        assert!(v.description.contains("Sources: demo, feedback_c"));
    }
}
