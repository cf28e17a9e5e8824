//! The programmed feedback teacher (ALGORITHMS sections 4, 7 and 11): looks
//! at what the review page shows ([`ReviewView`]: the ground path, the
//! support colour of each step, the goal and the visible outcome) and
//! answers like a person would, with segments of the path and, for each,
//! one operator of the task's list (Table 5.3 for positioning), a credit
//! or a critique. The answer is an `lfd-feedback` annotation naming the log
//! hash and the episode. It never sees the policy, its data or the test
//! set, and it writes no dataset rows: `lfd apply` turns its annotations
//! into points exactly as it does a person's.
//!
//! Rules of thumb, in order (distances on the drawn path, `d` the distance
//! to the goal):
//!
//! 1. The robot hardly moved: if the goal is off to the side, "start
//!    turning" toward it over the whole run; otherwise nothing (Table 5.3
//!    has no operator that starts a translation from rest).
//! 2. Good (stopped within the good position and heading errors): nothing;
//!    with [`FeedbackStyle::CorrectionsAndCredit`], credit for the runs of
//!    weakly supported (dark or light blue) steps.
//! 3. Overshoot (came within 0.5 m, came to rest more than the margin
//!    further):
//!    "smooth translational speed dec" from where the goal was 1 m beyond
//!    the closest point up to it, and "stop all motion" for the second
//!    after it if the robot was still moving.
//! 4. Kept moving to the end (no rest): "stop all motion" after the
//!    closest approach when that was within 0.5 m; otherwise the turn
//!    correction of rule 7 over the moving part that pointed away from the
//!    goal.
//! 5. Position fine, heading wrong: "start turning" ccw or cw (the sign of
//!    goal heading minus final heading) over the last second of motion and
//!    the rest after it.
//! 6. Stopped short, with the goal straight ahead and never closer than at
//!    the end: "smooth translational speed inc" over the braking part.
//!    Stopped elsewhere after a smooth path (no reversal, not much longer
//!    than needed): "reset goal" over the whole run, remembering it as a
//!    good way to reach where it stopped (thesis 5.4.1.2).
//! 7. Otherwise (a wandering path that missed to one side): over the
//!    approach, "turn tightness more" if the robot was already turning
//!    toward the goal's side, else "start turning" toward it.
//!
//! With [`FeedbackStyle::Critique`] the segments of rules 3 to 7 are
//! critiqued instead (Binary Critiquing); rule 6's reset goal has no
//! critique counterpart and is left out.
//!
//! Action corrections cover at most `max_segment_s` (3 s): a person selects
//! the part that went wrong. A person's selections are not exact: every segment end moves by a
//! seeded random number of steps (at most `selection_jitter_steps`). The
//! seed is mixed with the episode number and the drawn path (its length and
//! final pose), so the same execution always gets the same answer, whatever
//! build wrote its log (the log hash covers the build's git hash).

use lfd_feedback::{
    Annotation, AnnotationFile, ExecutionRef, Feedback, Item, OperatorSet, Segment,
};
use lfd_policy::SupportClass;
use lfd_task::{angle_difference, wrap_angle};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::teachers::review::{ReviewPoint, ReviewView};
use lfd_rmp_sim::{SeededRng, derive_seed};

/// What kind of answers the teacher gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FeedbackStyle {
    /// Advice-operators only (A-OPI, the positioning study's Feedback
    /// policies).
    Corrections,
    /// Advice-operators, and credit for good, weakly supported behaviour.
    CorrectionsAndCredit,
    /// Critiques of bad segments only (Binary Critiquing).
    Critique,
}

/// The teacher's thresholds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FeedbackTeacherConfig {
    /// Teacher id, recorded in annotations and on every point they make.
    pub name: String,
    /// Kind of answers.
    pub style: FeedbackStyle,
    /// A final position this close is good (m).
    pub good_position_m: f64,
    /// A final heading this close is good (rad).
    pub good_heading_rad: f64,
    /// Ending further than this beyond the closest approach is an
    /// overshoot (m).
    pub overshoot_margin_m: f64,
    /// Slowing down should have begun this far before the closest
    /// approach (m).
    pub slow_zone_m: f64,
    /// Length of a "last part of the motion" segment (s).
    pub tail_s: f64,
    /// Longest segment of an action correction (s): a person selects the
    /// part that went wrong, not a whole run gone astray.
    pub max_segment_s: f64,
    /// Largest shift of a segment end, in steps.
    pub selection_jitter_steps: u32,
    /// Shortest run of weakly supported steps worth a credit.
    pub credit_min_steps: usize,
}

impl Default for FeedbackTeacherConfig {
    fn default() -> Self {
        Self {
            name: "sim-advisor".to_owned(),
            style: FeedbackStyle::Corrections,
            good_position_m: 0.25,
            good_heading_rad: 0.3,
            overshoot_margin_m: 0.15,
            slow_zone_m: 1.0,
            tail_s: 1.0,
            max_segment_s: 3.0,
            selection_jitter_steps: 3,
            credit_min_steps: 8,
        }
    }
}

/// What the teacher made of an execution.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Reached the goal pose well enough.
    Good,
    /// Barely moved.
    NotMoving,
    /// Drove past the goal.
    Overshoot,
    /// Still moving when the run ended.
    KeptMoving,
    /// Right place, wrong heading.
    WrongHeading,
    /// Stopped short, straight before the goal.
    StoppedShort,
    /// Stopped elsewhere after a good-looking path.
    OffTarget,
    /// Missed to one side along a poor path.
    Missed,
}

/// The teacher's answer.
#[derive(Debug, Clone, PartialEq)]
pub struct Review {
    /// What the teacher saw.
    pub verdict: Verdict,
    /// The annotation, when there is something to say.
    pub annotation: Option<Annotation>,
}

impl Review {
    /// The annotation as a parsed file named `file` (written in canonical
    /// form and parsed back, so it passed every check a hand-written file
    /// gets).
    pub fn annotation_file(&self, file: &str) -> Result<Option<AnnotationFile>, Error> {
        self.annotation
            .as_ref()
            .map(|a| {
                AnnotationFile::from_annotation(file, a).map_err(|source| Error::Feedback {
                    what: "checking the teacher's annotation",
                    source: Box::new(source),
                })
            })
            .transpose()
    }

    /// The annotation file's text (canonical form), if any.
    pub fn annotation_text(&self) -> Option<String> {
        self.annotation.as_ref().map(Annotation::to_toml)
    }
}

/// Operators (and parameters) the rules use.
const USED: [(&str, &[&str]); 5] = [
    ("reset_goal", &[]),
    ("start_turning", &["cw", "ccw"]),
    ("smooth_translational_speed", &["dec", "inc"]),
    ("turn_tightness", &["less", "more"]),
    ("stop_all_motion", &[]),
];

/// The programmed feedback teacher (module documentation).
#[derive(Debug, Clone)]
pub struct FeedbackTeacher {
    config: FeedbackTeacherConfig,
    operator_set: String,
    seed: u64,
}

/// One item before jitter: path positions `first..=last`.
struct Draft {
    first: usize,
    last: usize,
    feedback: Feedback,
    note: &'static str,
}

impl FeedbackTeacher {
    /// A teacher choosing from `operators` (which must offer the operators
    /// the rules use, with their parameters: Table 5.3 does), seeded.
    pub fn new(
        config: FeedbackTeacherConfig,
        operators: &OperatorSet,
        seed: u64,
    ) -> Result<Self, Error> {
        let offered = operators.offered();
        for (name, params) in USED {
            let Some(info) = offered.iter().find(|o| o.name == name) else {
                return Err(Error::MissingOperator {
                    set: operators.name().to_owned(),
                    operator: name,
                    param: None,
                });
            };
            if let Some(p) = params.iter().find(|p| !info.params.iter().any(|q| q == *p)) {
                return Err(Error::MissingOperator {
                    set: operators.name().to_owned(),
                    operator: name,
                    param: Some(p),
                });
            }
        }
        for (field, value) in [
            ("feedback.good_position_m", config.good_position_m),
            ("feedback.good_heading_rad", config.good_heading_rad),
            ("feedback.overshoot_margin_m", config.overshoot_margin_m),
            ("feedback.slow_zone_m", config.slow_zone_m),
            ("feedback.tail_s", config.tail_s),
            ("feedback.max_segment_s", config.max_segment_s),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::InvalidConfig {
                    field,
                    value,
                    reason: "must be a positive finite number",
                });
            }
        }
        Ok(Self {
            config,
            operator_set: operators.name().to_owned(),
            seed,
        })
    }

    /// The teacher's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }

    /// Reviews one execution. Deterministic in (seed, view).
    pub fn review(&self, view: &ReviewView) -> Review {
        let (verdict, drafts) = self.judge(view);
        let drafts: Vec<Draft> = match self.config.style {
            FeedbackStyle::Corrections => drafts
                .into_iter()
                .filter(|d| !matches!(d.feedback, Feedback::Credit))
                .collect(),
            FeedbackStyle::CorrectionsAndCredit => drafts,
            FeedbackStyle::Critique => drafts
                .into_iter()
                .filter_map(|d| match &d.feedback {
                    Feedback::Operator { name, .. } if name != "reset_goal" => Some(Draft {
                        feedback: Feedback::Critique,
                        ..d
                    }),
                    _ => None,
                })
                .collect(),
        };
        if drafts.is_empty() {
            return Review {
                verdict,
                annotation: None,
            };
        }
        // Mixed with what the page shows (episode, path length, final pose),
        // not with the log hash: the hash covers the build recorded in the
        // log's metadata, and the answer must not change with it.
        let mut key = format!("review:{}", view.path.len());
        if let Some(l) = view.path.last() {
            key.push_str(&format!(
                ":{:x}:{:x}:{:x}",
                l.x_m.to_bits(),
                l.y_m.to_bits(),
                l.theta_rad.to_bits()
            ));
        }
        let mut rng = SeededRng::new(derive_seed(self.seed, &key, view.episode_id), 0x6665_6564);
        let n = view.path.len();
        let j = i64::from(self.config.selection_jitter_steps);
        let mut items = Vec::with_capacity(drafts.len());
        let mut floor = 0usize;
        for d in drafts {
            let mut shift = |i: usize| {
                let s = i as i64 + rng.int_inclusive(-j, j);
                s.clamp(0, n as i64 - 1) as usize
            };
            let mut first = shift(d.first).max(floor);
            let mut last = shift(d.last).max(first);
            if first >= n {
                break;
            }
            last = last.min(n - 1);
            first = first.min(last);
            floor = last + 1;
            items.push(Item {
                segment: Segment::Steps {
                    first: view.path[first].step_index,
                    last: view.path[last].step_index,
                },
                feedback: d.feedback,
                note: Some(d.note.to_owned()),
            });
        }
        Review {
            verdict,
            annotation: Some(Annotation {
                teacher: self.config.name.clone(),
                task: Some(view.task.clone()),
                operator_set: Some(self.operator_set.clone()),
                allow_operator_overlap: false,
                execution: ExecutionRef {
                    log_sha256: view.log_sha256.to_ascii_lowercase(),
                    episode_id: view.episode_id,
                },
                items,
            }),
        }
    }

    fn judge(&self, view: &ReviewView) -> (Verdict, Vec<Draft>) {
        let c = &self.config;
        let p = &view.path;
        let n = p.len();
        let o = view.outcome;
        let g = view.goal;
        if n < 2 {
            return (Verdict::NotMoving, Vec::new());
        }
        let last = n - 1;
        let dist: Vec<f64> = p
            .iter()
            .map(|q| (g.x_m - q.x_m).hypot(g.y_m - q.y_m))
            .collect();
        let bearing =
            |q: &ReviewPoint| wrap_angle((g.y_m - q.y_m).atan2(g.x_m - q.x_m) - q.theta_rad);
        let bearings: Vec<f64> = p.iter().map(bearing).collect();
        let speed = speeds(p);
        let turn = turn_rates(p);
        let path_length: f64 = p
            .windows(2)
            .map(|w| (w[1].x_m - w[0].x_m).hypot(w[1].y_m - w[0].y_m))
            .sum();
        let (i_min, d_min) =
            dist.iter()
                .enumerate()
                .fold(
                    (0, f64::INFINITY),
                    |(bi, bd), (i, &d)| if d < bd { (i, d) } else { (bi, bd) },
                );
        let tail_steps = steps_in(p, c.tail_s);
        let max_steps = steps_in(p, c.max_segment_s);
        let moving = |i: usize| speed[i] > 0.05 || turn[i].abs() > 0.1;
        let last_moving = (0..n).rev().find(|&i| moving(i));

        // 1. Barely moved.
        if path_length < 0.1 {
            let b = bearing(&p[0]);
            let drafts = if b.abs() > 0.3 {
                vec![Draft {
                    first: 0,
                    last,
                    feedback: op("start_turning", Some(turn_dir(b))),
                    note: "did not move: turn toward the goal",
                }]
            } else {
                Vec::new()
            };
            return (Verdict::NotMoving, drafts);
        }

        // 2. Good.
        if o.at_rest
            && o.position_error_m < c.good_position_m
            && o.heading_error_rad.abs() < c.good_heading_rad
        {
            return (Verdict::Good, credit_weak_support(p, c.credit_min_steps));
        }

        // 3. Overshoot.
        if o.at_rest && d_min < 0.5 && dist[last] > d_min + c.overshoot_margin_m && i_min < last {
            let zone = (0..=i_min)
                .find(|&i| dist[i] <= d_min + c.slow_zone_m)
                .unwrap_or(i_min)
                .max(i_min.saturating_sub(max_steps));
            let mut drafts = vec![Draft {
                first: zone,
                last: i_min,
                feedback: op("smooth_translational_speed", Some("dec")),
                note: "overshot the goal: slow down on the approach",
            }];
            let after = (i_min + 1).min(last);
            let end = (i_min + tail_steps).min(last);
            if after <= end && (after..=end).any(&moving) {
                drafts.push(Draft {
                    first: after,
                    last: end,
                    feedback: op("stop_all_motion", None),
                    note: "should have stopped at the goal",
                });
            }
            return (Verdict::Overshoot, drafts);
        }

        // 4. Still moving at the end.
        if !o.at_rest {
            if d_min < 0.5 {
                let end = (i_min + tail_steps).min(last);
                return (
                    Verdict::KeptMoving,
                    vec![Draft {
                        first: i_min,
                        last: end,
                        feedback: op("stop_all_motion", None),
                        note: "reached the goal but kept moving",
                    }],
                );
            }
            return (
                Verdict::Missed,
                self.turn_correction(&bearings, &speed, &turn, max_steps),
            );
        }

        // 5. Right place, wrong heading.
        if o.position_error_m < 2.0 * c.good_position_m
            && o.heading_error_rad.abs() >= c.good_heading_rad
        {
            let stop = last_moving.unwrap_or(last);
            let first = stop.saturating_sub(tail_steps);
            return (
                Verdict::WrongHeading,
                vec![Draft {
                    first,
                    last,
                    feedback: op("start_turning", Some(turn_dir(o.heading_error_rad))),
                    note: "right place, wrong heading: turn toward the goal heading",
                }],
            );
        }

        // 6. Stopped in the wrong place.
        let straight = (p[last].x_m - p[0].x_m).hypot(p[last].y_m - p[0].y_m);
        let smooth = !reverses(p, &speed) && path_length <= 1.5 * straight + 0.5;
        let short = dist[last] <= d_min + 0.05 && bearing(&p[last]).abs() < 0.5;
        if short && let Some(stop) = last_moving {
            let peak = (0..=stop).map(|i| speed[i]).fold(0.0, f64::max);
            let brake = (0..=stop)
                .rev()
                .find(|&i| speed[i] >= 0.7 * peak)
                .unwrap_or(0)
                .max(stop.saturating_sub(max_steps));
            return (
                Verdict::StoppedShort,
                vec![Draft {
                    first: brake,
                    last: stop,
                    feedback: op("smooth_translational_speed", Some("inc")),
                    note: "stopped short of the goal: keep driving",
                }],
            );
        }
        if smooth {
            return (
                Verdict::OffTarget,
                vec![Draft {
                    first: 0,
                    last,
                    feedback: op("reset_goal", None),
                    note: "a good drive, to the wrong place: remember where it went",
                }],
            );
        }

        // 7. Missed along a poor path.
        (
            Verdict::Missed,
            self.turn_correction(&bearings, &speed, &turn, max_steps),
        )
    }

    /// Over the moving part where the goal was off to one side: turn
    /// tighter if already turning that way, else start turning.
    fn turn_correction(
        &self,
        bearings: &[f64],
        speed: &[f64],
        turn: &[f64],
        max_steps: usize,
    ) -> Vec<Draft> {
        let off = |i: usize| speed[i] > 0.05 && bearings[i].abs() > 0.5;
        let Some(first) = (0..bearings.len()).find(|&i| off(i)) else {
            return Vec::new();
        };
        let side = bearings[first].signum();
        let mut last = first;
        while last + 1 < bearings.len()
            && last - first + 1 < max_steps
            && off(last + 1)
            && bearings[last + 1].signum() == side
        {
            last += 1;
        }
        let mean_turn = turn[first..=last].iter().sum::<f64>() / (last - first + 1) as f64;
        let feedback = if mean_turn.signum() == side && mean_turn.abs() > 0.05 {
            op("turn_tightness", Some("more"))
        } else {
            op("start_turning", Some(turn_dir(side)))
        };
        vec![Draft {
            first,
            last,
            feedback,
            note: "missed the goal to the side: turn toward it",
        }]
    }
}

fn op(name: &str, param: Option<&str>) -> Feedback {
    Feedback::Operator {
        name: name.to_owned(),
        param: param.map(str::to_owned),
    }
}

/// `ccw` for a positive angle to turn through, `cw` otherwise.
fn turn_dir(angle_rad: f64) -> &'static str {
    if angle_rad > 0.0 { "ccw" } else { "cw" }
}

/// Number of path points spanning `duration_s` (at least 1).
fn steps_in(p: &[ReviewPoint], duration_s: f64) -> usize {
    if p.len() < 2 {
        return 1;
    }
    let span = p[p.len() - 1].time_s - p[0].time_s;
    if span <= 0.0 {
        return 1;
    }
    let per_s = (p.len() - 1) as f64 / span;
    ((duration_s * per_s).round() as usize).max(1)
}

/// Speed along the drawn path (central differences, m/s).
fn speeds(p: &[ReviewPoint]) -> Vec<f64> {
    (0..p.len())
        .map(|i| {
            let a = &p[i.saturating_sub(1)];
            let b = &p[(i + 1).min(p.len() - 1)];
            let dt = b.time_s - a.time_s;
            if dt > 0.0 {
                (b.x_m - a.x_m).hypot(b.y_m - a.y_m) / dt
            } else {
                0.0
            }
        })
        .collect()
}

/// Turn rate along the drawn path (rad/s).
fn turn_rates(p: &[ReviewPoint]) -> Vec<f64> {
    (0..p.len())
        .map(|i| {
            let a = &p[i.saturating_sub(1)];
            let b = &p[(i + 1).min(p.len() - 1)];
            let dt = b.time_s - a.time_s;
            if dt > 0.0 {
                angle_difference(b.theta_rad, a.theta_rad) / dt
            } else {
                0.0
            }
        })
        .collect()
}

/// Whether the robot drove backwards at some point while moving.
fn reverses(p: &[ReviewPoint], speed: &[f64]) -> bool {
    p.windows(2).zip(speed).any(|(w, s)| {
        let forward = (w[1].x_m - w[0].x_m) * w[0].theta_rad.cos()
            + (w[1].y_m - w[0].y_m) * w[0].theta_rad.sin();
        *s > 0.05 && forward < 0.0
    })
}

/// Credits for runs of weakly supported steps.
fn credit_weak_support(p: &[ReviewPoint], min_steps: usize) -> Vec<Draft> {
    let weak = |q: &ReviewPoint| {
        matches!(
            q.support,
            Some(SupportClass::DarkBlue | SupportClass::LightBlue)
        )
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < p.len() {
        if !weak(&p[i]) {
            i += 1;
            continue;
        }
        let start = i;
        while i < p.len() && weak(&p[i]) {
            i += 1;
        }
        if i - start >= min_steps.max(1) {
            out.push(Draft {
                first: start,
                last: i - 1,
                feedback: Feedback::Credit,
                note: "good behaviour where the data is thin",
            });
        }
    }
    out
}
