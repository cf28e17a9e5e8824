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
//! What it answers (issue 12, item 3; ARCHITECTURE.md "Teachers and
//! world"): every fault it sees in a run, each over its own segment, and,
//! with [`FeedbackStyle::CorrectionsAndCredit`] (the default), positive
//! credit for good parts of the run that the page shows weakly supported
//! (dark or light blue; thesis 2.3.1.1 and 6.2, lines 424 and 1606). A
//! good run (stopped within the good position and heading errors) gets no
//! correction ("if the execution is considered poor, the advisor offers
//! policy improvement information", line 1172), only its credits.
//!
//! Faults of a poor run (distances on the drawn path, `d` the distance to
//! the goal), each answered when seen:
//!
//! 1. The robot hardly moved at all: "start turning" toward the goal over
//!    the whole run if it is off to the side; else "translational
//!    acceleration inc" (Table 5.3's operator 6, a ramp that starts a
//!    translation from rest) over the first `start_ramp_s`. Nothing else.
//! 2. Hesitation: it stood still for `hesitation_s` or more before it first
//!    moved: the same two answers over the `start_ramp_s` before it moved.
//! 3. Pointing away: each run of steps that moved with the goal more than
//!    0.5 rad off the heading, further than `far_m` from it, and did not
//!    come around: "turn tightness more" if it was turning toward the
//!    goal's side, else "start turning" toward it.
//! 4. How it ended, one of:
//!    - overshoot (came within 0.5 m, came to rest more than the margin
//!      further): "smooth translational speed dec" from where the goal was
//!      `slow_zone_m` beyond the closest point up to it, and "stop all
//!      motion" for the `tail_s` after it if the robot was still moving;
//!    - kept moving to the end after coming within 0.5 m: "stop all
//!      motion" from the closest approach;
//!    - stopped short, the goal straight ahead and never closer than at
//!      the end: "smooth translational speed inc" over the braking part
//!      and, if it then stood still for `hesitation_s` or more,
//!      "translational acceleration inc" over the first `start_ramp_s` of
//!      the standing;
//!    - stopped elsewhere after a smooth path (no reversal, not much longer
//!      than needed): "reset goal" over the whole run, remembering it as a
//!      good way to reach where it stopped (thesis 5.4.1.2); this answer
//!      covers the whole run and is the only one given.
//! 5. Wrong final heading, at rest within the task's success radius
//!    (1 m): "start turning" ccw or cw (the sign of goal heading minus
//!    final heading) over the last `tail_s` of motion and the rest after
//!    it.
//!
//! Segments never overlap: the answers are placed in the order above, each
//! on the longest part of its segment no earlier answer took; credits come
//! last. A segment is as long as the fault (thesis 2.3.2.2, line 430:
//! segment sizes "may range from a single point to all points in the
//! trajectory"), up to `max_segment_s` (default 60 s, no cap in practice).
//!
//! With [`FeedbackStyle::Critique`] the fault segments are critiqued
//! instead (Binary Critiquing); reset goal has no critique counterpart and
//! is left out; credits are not given.
//!
//! A person's selections are not exact: every segment end moves by a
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
    /// Advice-operators, and credit for good, weakly supported behaviour
    /// (the default).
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
    /// Longest segment of an answer (s). The thesis's teacher selects
    /// segments of any size (line 430); the default, 60 s, is longer than
    /// any run.
    pub max_segment_s: f64,
    /// Largest shift of a segment end, in steps.
    pub selection_jitter_steps: u32,
    /// Shortest run of weakly supported steps worth a credit.
    pub credit_min_steps: usize,
    /// Length of a "should have started moving" ramp (s): operator 6 at
    /// the robot's standard 0.5 m/s^2 reaches 0.75 m/s in 1.5 s.
    pub start_ramp_s: f64,
    /// Standing still this long before first moving is a hesitation (s).
    pub hesitation_s: f64,
    /// Pointing away from the goal is judged only further than this (m).
    pub far_m: f64,
}

impl Default for FeedbackTeacherConfig {
    fn default() -> Self {
        Self {
            name: "sim-advisor".to_owned(),
            style: FeedbackStyle::CorrectionsAndCredit,
            good_position_m: 0.25,
            good_heading_rad: 0.3,
            overshoot_margin_m: 0.15,
            slow_zone_m: 1.0,
            tail_s: 1.0,
            max_segment_s: 60.0,
            selection_jitter_steps: 3,
            credit_min_steps: 8,
            start_ramp_s: 1.5,
            hesitation_s: 1.0,
            far_m: 1.0,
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
    /// Ended well enough in position and heading for a poor run's end, but
    /// hesitated or pointed away on the way.
    PoorPath,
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
const USED: [(&str, &[&str]); 6] = [
    ("reset_goal", &[]),
    ("start_turning", &["cw", "ccw"]),
    ("smooth_translational_speed", &["dec", "inc"]),
    ("translational_acceleration", &["inc"]),
    ("turn_tightness", &["less", "more"]),
    ("stop_all_motion", &[]),
];

/// Refuses an operator set that lacks an operator (or a parameter of it)
/// a teacher's rules use, naming both.
pub(crate) fn require_operators(
    operators: &OperatorSet,
    used: &[(&'static str, &'static [&'static str])],
) -> Result<(), Error> {
    for &(name, params) in used {
        require_operator(operators, name, params.iter().copied())?;
    }
    Ok(())
}

/// Refuses `operators` unless it offers `name` with every one of `params`.
pub(crate) fn require_operator(
    operators: &OperatorSet,
    name: &'static str,
    params: impl IntoIterator<Item = &'static str>,
) -> Result<(), Error> {
    let offered = operators.offered();
    let Some(info) = offered.iter().find(|o| o.name == name) else {
        return Err(Error::MissingOperator {
            set: operators.name().to_owned(),
            operator: name,
            param: None,
        });
    };
    match params
        .into_iter()
        .find(|p| !info.params.iter().any(|q| q == p))
    {
        Some(p) => Err(Error::MissingOperator {
            set: operators.name().to_owned(),
            operator: name,
            param: Some(p),
        }),
        None => Ok(()),
    }
}

/// Refuses a teacher threshold that is not a positive finite number,
/// naming its field.
pub(crate) fn require_positive(fields: &[(&'static str, f64)]) -> Result<(), Error> {
    for &(field, value) in fields {
        if !(value.is_finite() && value > 0.0) {
            return Err(Error::InvalidConfig {
                field,
                value,
                reason: "must be a positive finite number",
            });
        }
    }
    Ok(())
}

/// The programmed feedback teacher (module documentation).
#[derive(Debug, Clone)]
pub struct FeedbackTeacher {
    config: FeedbackTeacherConfig,
    operator_set: String,
    seed: u64,
}

/// One item before jitter: path positions `first..=last`.
pub(crate) struct Draft {
    pub(crate) first: usize,
    pub(crate) last: usize,
    pub(crate) feedback: Feedback,
    pub(crate) note: &'static str,
}

impl FeedbackTeacher {
    /// A teacher choosing from `operators` (which must offer the operators
    /// the rules use, with their parameters: Table 5.3 does), seeded.
    pub fn new(
        config: FeedbackTeacherConfig,
        operators: &OperatorSet,
        seed: u64,
    ) -> Result<Self, Error> {
        require_operators(operators, &USED)?;
        require_positive(&[
            ("feedback.good_position_m", config.good_position_m),
            ("feedback.good_heading_rad", config.good_heading_rad),
            ("feedback.overshoot_margin_m", config.overshoot_margin_m),
            ("feedback.slow_zone_m", config.slow_zone_m),
            ("feedback.tail_s", config.tail_s),
            ("feedback.max_segment_s", config.max_segment_s),
            ("feedback.start_ramp_s", config.start_ramp_s),
            ("feedback.hesitation_s", config.hesitation_s),
            ("feedback.far_m", config.far_m),
        ])?;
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
        let drafts = place(
            drafts,
            view.path.len(),
            steps_in(&view.path, self.config.max_segment_s),
        );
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
        Review {
            verdict,
            annotation: Some(annotation_of(
                drafts,
                view,
                self.seed,
                self.config.selection_jitter_steps,
                &self.config.name,
                Some(&self.operator_set),
            )),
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
        let ramp_steps = steps_in(p, c.start_ramp_s);
        let moving = |i: usize| speed[i] > 0.05 || turn[i].abs() > 0.1;
        let first_moving = (0..n).find(|&i| moving(i));
        let last_moving = (0..n).rev().find(|&i| moving(i));
        // Start moving from rest, toward the goal: turn if it is off to the
        // side, else accelerate (operator 6).
        let start_moving = |first: usize, last: usize, note: &'static str| {
            let b = bearings[first];
            let feedback = if b.abs() > 0.3 {
                op("start_turning", Some(turn_dir(b)))
            } else {
                op("translational_acceleration", Some("inc"))
            };
            Draft {
                first,
                last,
                feedback,
                note,
            }
        };

        // 1. Barely moved.
        if path_length < 0.1 {
            let ramp = if bearings[0].abs() > 0.3 {
                last
            } else {
                ramp_steps.min(last)
            };
            return (
                Verdict::NotMoving,
                vec![start_moving(0, ramp, "did not move: start toward the goal")],
            );
        }

        // Good: no corrections, credit for the weakly supported parts.
        if o.at_rest
            && o.position_error_m < c.good_position_m
            && o.heading_error_rad.abs() < c.good_heading_rad
        {
            let all = vec![true; n];
            return (
                Verdict::Good,
                credit_weak_support(p, &all, c.credit_min_steps),
            );
        }

        let mut drafts = Vec::new();
        let mut verdict = None;

        // 2. Hesitation at the start.
        if let Some(i0) = first_moving
            && i0 >= steps_in(p, c.hesitation_s)
        {
            drafts.push(start_moving(
                i0.saturating_sub(ramp_steps),
                i0,
                "stood still before starting: start toward the goal",
            ));
        }

        // 3. Pointing away, far from the goal.
        drafts.extend(pointing_away(&bearings, &dist, &speed, &turn, c.far_m));

        // 4. How it ended.
        let straight = (p[last].x_m - p[0].x_m).hypot(p[last].y_m - p[0].y_m);
        let smooth = !reverses(p, &speed) && path_length <= 1.5 * straight + 0.5;
        let short = dist[last] <= d_min + 0.05 && bearings[last].abs() < 0.5;
        if o.at_rest && d_min < 0.5 && dist[last] > d_min + c.overshoot_margin_m && i_min < last {
            verdict = Some(Verdict::Overshoot);
            let zone = (0..=i_min)
                .find(|&i| dist[i] <= d_min + c.slow_zone_m)
                .unwrap_or(i_min);
            drafts.push(Draft {
                first: zone,
                last: i_min,
                feedback: op("smooth_translational_speed", Some("dec")),
                note: "overshot the goal: slow down on the approach",
            });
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
        } else if !o.at_rest {
            if d_min < 0.5 {
                verdict = Some(Verdict::KeptMoving);
                drafts.push(Draft {
                    first: i_min,
                    last: (i_min + tail_steps).min(last),
                    feedback: op("stop_all_motion", None),
                    note: "reached the goal but kept moving",
                });
            } else {
                verdict = Some(Verdict::Missed);
            }
        } else if o.position_error_m >= 2.0 * c.good_position_m {
            if short && let Some(stop) = last_moving {
                verdict = Some(Verdict::StoppedShort);
                let peak = (0..=stop).map(|i| speed[i]).fold(0.0, f64::max);
                let brake = (0..=stop)
                    .rev()
                    .find(|&i| speed[i] >= 0.7 * peak)
                    .unwrap_or(0);
                drafts.push(Draft {
                    first: brake,
                    last: stop,
                    feedback: op("smooth_translational_speed", Some("inc")),
                    note: "stopped short of the goal: keep driving",
                });
                if last - stop >= steps_in(p, c.hesitation_s) {
                    drafts.push(Draft {
                        first: stop + 1,
                        last: (stop + ramp_steps).min(last),
                        feedback: op("translational_acceleration", Some("inc")),
                        note: "stood still short of the goal: drive on",
                    });
                }
            } else if smooth {
                return (
                    Verdict::OffTarget,
                    vec![Draft {
                        first: 0,
                        last,
                        feedback: op("reset_goal", None),
                        note: "a good drive, to the wrong place: remember where it went",
                    }],
                );
            } else {
                verdict = Some(Verdict::Missed);
            }
        }

        // 5. Wrong final heading near the goal.
        if o.at_rest
            && o.position_error_m < SUCCESS_RADIUS_M
            && o.heading_error_rad.abs() >= c.good_heading_rad
        {
            verdict = verdict.or(Some(Verdict::WrongHeading));
            let stop = last_moving.unwrap_or(last);
            drafts.push(Draft {
                first: stop.saturating_sub(tail_steps),
                last,
                feedback: op("start_turning", Some(turn_dir(o.heading_error_rad))),
                note: "wrong heading at the end: turn toward the goal heading",
            });
        }

        // Credit: weakly supported steps that drove toward the goal, before
        // the closest approach.
        let good: Vec<bool> = (0..n)
            .map(|i| {
                i <= i_min
                    && speed[i] > 0.05
                    && bearings[i].abs() < 0.3
                    && dist[i] > c.good_position_m
            })
            .collect();
        drafts.extend(credit_weak_support(p, &good, c.credit_min_steps));
        let verdict = verdict.unwrap_or(
            if drafts
                .iter()
                .any(|d| !matches!(d.feedback, Feedback::Credit))
            {
                Verdict::PoorPath
            } else {
                Verdict::Missed
            },
        );
        (verdict, drafts)
    }
}

/// The annotation of `drafts` on `view`, every segment end moved by a
/// seeded number of steps (at most `jitter_steps`) as a person's selection
/// is, segments kept apart. The seed is mixed with what the page shows
/// (episode, path length, final pose), not with the log hash: the hash
/// covers the build recorded in the log's metadata, and the answer must not
/// change with it.
pub(crate) fn annotation_of(
    drafts: Vec<Draft>,
    view: &ReviewView,
    seed: u64,
    jitter_steps: u32,
    teacher: &str,
    operator_set: Option<&str>,
) -> Annotation {
    let mut key = format!("review:{}", view.path.len());
    if let Some(l) = view.path.last() {
        key.push_str(&format!(
            ":{:x}:{:x}:{:x}",
            l.x_m.to_bits(),
            l.y_m.to_bits(),
            l.theta_rad.to_bits()
        ));
    }
    let mut rng = SeededRng::new(derive_seed(seed, &key, view.episode_id), 0x6665_6564);
    let n = view.path.len();
    let j = i64::from(jitter_steps);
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
    Annotation {
        teacher: teacher.to_owned(),
        task: Some(view.task.clone()),
        operator_set: operator_set.map(str::to_owned),
        allow_operator_overlap: false,
        execution: ExecutionRef {
            log_sha256: view.log_sha256.to_ascii_lowercase(),
            episode_id: view.episode_id,
        },
        items,
    }
}

/// The task's success radius (thesis line 1188: `e_xy < 1.0 m`): within it
/// a wrong final heading is worth a correction.
const SUCCESS_RADIUS_M: f64 = 1.0;

/// Runs of steps that moved with the goal more than 0.5 rad to one side,
/// further than `far_m`, and did not come around (the bearing not at least
/// 0.1 rad smaller at the run's end): turn tighter if already turning that
/// way, else start turning.
fn pointing_away(
    bearings: &[f64],
    dist: &[f64],
    speed: &[f64],
    turn: &[f64],
    far_m: f64,
) -> Vec<Draft> {
    let off = |i: usize| speed[i] > 0.05 && bearings[i].abs() > 0.5 && dist[i] > far_m;
    let mut out = Vec::new();
    let mut i = 0;
    while i < bearings.len() {
        if !off(i) {
            i += 1;
            continue;
        }
        let first = i;
        let side = bearings[first].signum();
        while i + 1 < bearings.len() && off(i + 1) && bearings[i + 1].signum() == side {
            i += 1;
        }
        let last = i;
        i += 1;
        if last - first + 1 < MIN_FAULT_STEPS {
            continue;
        }
        let mean_turn = turn[first..=last].iter().sum::<f64>() / (last - first + 1) as f64;
        let toward = mean_turn.signum() == side && mean_turn.abs() > 0.05;
        if toward && bearings[last].abs() < bearings[first].abs() - 0.1 {
            continue;
        }
        let feedback = if toward {
            op("turn_tightness", Some("more"))
        } else {
            op("start_turning", Some(turn_dir(side)))
        };
        out.push(Draft {
            first,
            last,
            feedback,
            note: "pointed away from the goal: turn toward it",
        });
    }
    out
}

/// A fault shorter than this many steps is not seen.
pub(crate) const MIN_FAULT_STEPS: usize = 5;

/// Places the drafts without overlap, in order: each keeps the longest part
/// of its segment (capped at `max_steps`, its end kept) that no earlier
/// draft took; a draft with nothing left is dropped. Returned in path order.
pub(crate) fn place(drafts: Vec<Draft>, n: usize, max_steps: usize) -> Vec<Draft> {
    let mut taken = vec![false; n];
    let mut out = Vec::with_capacity(drafts.len());
    for d in drafts {
        let last = d.last.min(n.saturating_sub(1));
        let mut best: Option<(usize, usize)> = None;
        let mut i = d.first;
        while i <= last {
            if taken[i] {
                i += 1;
                continue;
            }
            let a = i;
            while i < last && !taken[i + 1] {
                i += 1;
            }
            if best.is_none_or(|(b0, b1)| i - a > b1 - b0) {
                best = Some((a, i));
            }
            i += 1;
        }
        let Some((a, b)) = best else {
            continue;
        };
        let a = a.max(b.saturating_sub(max_steps.max(1) - 1));
        taken[a..=b].iter_mut().for_each(|t| *t = true);
        out.push(Draft {
            first: a,
            last: b,
            ..d
        });
    }
    out.sort_by_key(|d| d.first);
    out
}

pub(crate) fn op(name: &str, param: Option<&str>) -> Feedback {
    Feedback::Operator {
        name: name.to_owned(),
        param: param.map(str::to_owned),
    }
}

/// `ccw` for a positive angle to turn through, `cw` otherwise.
pub(crate) fn turn_dir(angle_rad: f64) -> &'static str {
    if angle_rad > 0.0 { "ccw" } else { "cw" }
}

/// Number of path points spanning `duration_s` (at least 1).
pub(crate) fn steps_in(p: &[ReviewPoint], duration_s: f64) -> usize {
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
pub(crate) fn speeds(p: &[ReviewPoint]) -> Vec<f64> {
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
pub(crate) fn turn_rates(p: &[ReviewPoint]) -> Vec<f64> {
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

/// Credits for runs of weakly supported steps that were good (`good[i]`).
pub(crate) fn credit_weak_support(
    p: &[ReviewPoint],
    good: &[bool],
    min_steps: usize,
) -> Vec<Draft> {
    let weak = |i: usize| {
        good[i]
            && matches!(
                p[i].support,
                Some(SupportClass::DarkBlue | SupportClass::LightBlue)
            )
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < p.len() {
        if !weak(i) {
            i += 1;
            continue;
        }
        let start = i;
        while i < p.len() && weak(i) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn draft(first: usize, last: usize, note: &'static str) -> Draft {
        Draft {
            first,
            last,
            feedback: Feedback::Credit,
            note,
        }
    }

    #[test]
    fn answers_are_placed_without_overlap_earlier_first() {
        // b overlaps a's end, c lies inside a, d spans both sides of a.
        let placed = place(
            vec![
                draft(10, 20, "a"),
                draft(15, 30, "b"),
                draft(12, 18, "c"),
                draft(0, 45, "d"),
            ],
            50,
            1000,
        );
        let spans: Vec<(usize, usize, &str)> =
            placed.iter().map(|d| (d.first, d.last, d.note)).collect();
        // c had nothing left; d keeps its longest free part (31..=45, not
        // 0..=9).
        assert_eq!(spans, [(10, 20, "a"), (21, 30, "b"), (31, 45, "d")]);
        // The cap keeps a segment's end.
        let capped = place(vec![draft(0, 49, "a")], 50, 10);
        assert_eq!((capped[0].first, capped[0].last), (40, 49));
        // An end past the path is cut to it.
        let cut = place(vec![draft(45, 99, "a")], 50, 1000);
        assert_eq!((cut[0].first, cut[0].last), (45, 49));
    }
}
