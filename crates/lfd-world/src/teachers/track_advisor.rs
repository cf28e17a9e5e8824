//! The programmed feedback teacher of the racetracks (thesis 6.2.1.2 and
//! 7.2.1.2; ALGORITHMS sections 7, 9 and 11): on the simplified racetrack
//! the FeedbackP and FeedbackC sources, on the chapter 6 racetrack the
//! feedback of both FPS phases. It looks at what the review page shows of
//! a racetrack run, the drawn (odometry) path on the track with the
//! support colour of each step and where the run ended, and answers with
//! segments, each with one operator of the track's table (Table 7.1 or
//! 6.1, [`TrackAnswers`]) or a credit. It never sees the policy, its data,
//! the weights or the test runs; `lfd apply` routes its items (to the DWL
//! sources by feedback type, to the FPS datasets by support).
//!
//! The rules, fixed before any racetrack feedback ran (ARCHITECTURE, "The
//! racetrack studies: set-up"; project choices where the thesis gives
//! none). `margin` is how far inside the robot-inset track a drawn point
//! is (the track's half width less the 0.3 m robot radius less the point's
//! distance from the centreline); the robot's turn and speed are read off
//! the drawn path:
//!
//! 1. **Left the track** (the path crosses the inset border): over the
//!    [`TrackAdvisorConfig::approach_s`] before it crossed, "curve inc" if
//!    the robot was already visibly turning (faster than 0.1 rad/s on the
//!    drawn path) away from the border it crossed (the curve was too wide),
//!    else "modify heading, static" away from it
//!    (`inc` turns left). On Table 6.1: "adjust turn, fractional tighten"
//!    and "modify speed, static (rot)" `cw`/`ccw`.
//! 2. **Closing on a border**: each run of steps inside
//!    [`TrackAdvisorConfig::near_border_m`] of the border and getting
//!    closer, from `approach_s / 2` before it: the same two answers.
//! 3. **Too slow**: each run of at least [`TrackAdvisorConfig::slow_s`]
//!    well inside the track (margin above
//!    [`TrackAdvisorConfig::safe_margin_m`]) below
//!    [`TrackAdvisorConfig::slow_mps`]: "modify linear speed, static inc"
//!    (Table 6.1: "modify speed, static (tr) inc"; the task is to drive
//!    the track, and its reward counts speed, Eq. 7.7; chapter 6's teacher
//!    drove the robot's speeds up toward its top speed, line 1514).
//! 4. **Credit**: runs of at least [`TrackAdvisorConfig::credit_min_steps`]
//!    steps that are good (margin above `safe_margin_m`, at least
//!    [`TrackAdvisorConfig::good_speed_mps`]) and drawn weakly supported
//!    (dark or light blue), as in the A-OPI and FPS studies (thesis lines
//!    424, 1606).
//!
//! Answers are placed in that order without overlap, and each segment end
//! moves by a seeded number of steps, as the positioning teacher's do.

use lfd_feedback::{Annotation, OperatorSet};
use lfd_track::{THESIS_ROBOT_RADIUS_M, Track};
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::teachers::feedback::{
    Draft, annotation_of, credit_weak_support, op, place, require_operator, require_positive,
    speeds, steps_in, turn_rates,
};
use crate::teachers::review::ReviewView;

/// A drawn path turning faster than this (rad/s) is visibly turning.
const TURNING_RADPS: f64 = 0.1;

/// The operators (and parameters) the rules answer with, by the track's
/// table.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TrackAnswers {
    /// A tighter turn (the curve was too wide): operator and parameter.
    pub tighter: (&'static str, &'static str),
    /// Turn left by a static step.
    pub left: (&'static str, &'static str),
    /// Turn right by a static step.
    pub right: (&'static str, &'static str),
    /// Faster by a static step.
    pub faster: (&'static str, &'static str),
}

impl TrackAnswers {
    /// Table 7.1 (`racetrack-table-7-1`): curve, heading static, linear
    /// speed static.
    pub const TABLE_7_1: Self = Self {
        tighter: ("curve", "inc"),
        left: ("heading_static", "inc"),
        right: ("heading_static", "dec"),
        faster: ("speed_static", "inc"),
    };
    /// Table 6.1 (`racetrack-table-6-1`): adjust turn fractional,
    /// rotational and translational speed static.
    pub const TABLE_6_1: Self = Self {
        tighter: ("adjust_turn", "tighten"),
        left: ("rot_static", "ccw"),
        right: ("rot_static", "cw"),
        faster: ("tr_static", "inc"),
    };

    /// The answers of the table `operators` holds: Table 6.1's when it
    /// offers `adjust_turn`, else Table 7.1's (checked when the teacher
    /// is made).
    pub fn for_set(operators: &OperatorSet) -> Self {
        if operators.offered().iter().any(|o| o.name == "adjust_turn") {
            Self::TABLE_6_1
        } else {
            Self::TABLE_7_1
        }
    }

    fn check(&self, operators: &OperatorSet) -> Result<(), Error> {
        for (name, param) in [self.tighter, self.left, self.right, self.faster] {
            require_operator(operators, name, [param])?;
        }
        Ok(())
    }
}

/// The racetrack teacher's thresholds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackAdvisorConfig {
    /// Teacher id, recorded in annotations.
    pub name: String,
    /// Largest shift of a segment end, in steps.
    pub selection_jitter_steps: u32,
    /// The part of the run before it left the track that is corrected (s).
    pub approach_s: f64,
    /// Closer than this to a border is close (m, inside the inset track).
    pub near_border_m: f64,
    /// Further than this from both borders is well inside (m).
    pub safe_margin_m: f64,
    /// Slower than this well inside the track is too slow (m/s).
    pub slow_mps: f64,
    /// Shortest slow stretch worth a correction (s).
    pub slow_s: f64,
    /// At least this fast, well inside the track, is good driving (m/s).
    pub good_speed_mps: f64,
    /// Shortest run of weakly supported good steps worth a credit.
    pub credit_min_steps: usize,
}

impl TrackAdvisorConfig {
    /// The thresholds for `task`: the defaults, and on the chapter 6
    /// racetrack (`racetrack-camera`, a robot of 3 m/s) too slow below 2
    /// m/s (two thirds of the top speed; line 1514: the teacher's feedback
    /// took the straight's speed toward 3 m/s) for half a second, and good
    /// driving from 1 m/s (project choices, set before the study ran).
    pub fn for_task(task: &str) -> Self {
        if task == lfd_task::RacetrackCamera::NAME {
            Self {
                slow_mps: 2.0,
                slow_s: 0.5,
                good_speed_mps: 1.0,
                ..Self::default()
            }
        } else {
            Self::default()
        }
    }
}

impl Default for TrackAdvisorConfig {
    fn default() -> Self {
        Self {
            name: "sim-track-advisor".to_owned(),
            selection_jitter_steps: 3,
            approach_s: 1.0,
            near_border_m: 0.1,
            safe_margin_m: 0.25,
            slow_mps: 0.4,
            slow_s: 1.0,
            good_speed_mps: 0.5,
            credit_min_steps: 8,
        }
    }
}

/// What the teacher made of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrackVerdict {
    /// Drove off the track.
    LeftTrack,
    /// Reached the finish line.
    Finished,
    /// Neither (stopped, or ran out of time).
    Stalled,
}

/// The racetrack feedback teacher (module documentation).
#[derive(Debug, Clone)]
pub struct TrackAdvisor {
    config: TrackAdvisorConfig,
    operator_set: String,
    answers: TrackAnswers,
    seed: u64,
}

impl TrackAdvisor {
    /// A teacher choosing from `operators` (which must offer Table 7.1's
    /// or 6.1's operators the rules answer with, [`TrackAnswers::for_set`]),
    /// seeded.
    pub fn new(
        config: TrackAdvisorConfig,
        operators: &OperatorSet,
        seed: u64,
    ) -> Result<Self, Error> {
        let answers = TrackAnswers::for_set(operators);
        answers.check(operators)?;
        require_positive(&[
            ("feedback.approach_s", config.approach_s),
            ("feedback.near_border_m", config.near_border_m),
            ("feedback.safe_margin_m", config.safe_margin_m),
            ("feedback.slow_mps", config.slow_mps),
            ("feedback.slow_s", config.slow_s),
            ("feedback.good_speed_mps", config.good_speed_mps),
        ])?;
        Ok(Self {
            config,
            operator_set: operators.name().to_owned(),
            answers,
            seed,
        })
    }

    /// Reviews one racetrack run drawn on `track`; `view.outcome.success`
    /// is whether it reached the finish. Deterministic in (seed, view).
    pub fn review(&self, view: &ReviewView, track: &Track) -> (TrackVerdict, Option<Annotation>) {
        let c = &self.config;
        let p = &view.path;
        let n = p.len();
        if n < 2 {
            return (TrackVerdict::Stalled, None);
        }
        let half_m = 0.5 * track.width_m() - THESIS_ROBOT_RADIUS_M;
        // Signed distance from the centreline (left positive) and margin.
        let lateral: Vec<Option<f64>> = p
            .iter()
            .map(|q| track.project([q.x_m, q.y_m]).map(|pr| pr.lateral_m))
            .collect();
        let margin: Vec<f64> = lateral
            .iter()
            .map(|l| l.map_or(f64::NEG_INFINITY, |l| half_m - l.abs()))
            .collect();
        let side = |i: usize| lateral[i].map_or(0.0, f64::signum);
        let speed = speeds(p);
        let turn = turn_rates(p);
        let approach = steps_in(p, c.approach_s);
        // Away from the border on `side` (+1 left): turn right is `dec`.
        let away = |first: usize, last: usize, s: f64, note: &'static str| {
            let mean_turn = turn[first..=last].iter().sum::<f64>() / (last - first + 1) as f64;
            let a = &self.answers;
            let (name, param) = if mean_turn * s < -TURNING_RADPS {
                a.tighter
            } else if s > 0.0 {
                a.right
            } else {
                a.left
            };
            let feedback = op(name, Some(param));
            Draft {
                first,
                last,
                feedback,
                note,
            }
        };
        let mut drafts = Vec::new();
        let off = (0..n).find(|&i| margin[i] < 0.0);
        let verdict = match off {
            Some(_) => TrackVerdict::LeftTrack,
            None if view.outcome.success => TrackVerdict::Finished,
            None => TrackVerdict::Stalled,
        };
        let end = off.unwrap_or(n - 1);
        // 1. Left the track.
        if let Some(k) = off {
            let s = if side(k) == 0.0 {
                side(k.saturating_sub(1))
            } else {
                side(k)
            };
            drafts.push(away(k.saturating_sub(approach), k, s, "left the track"));
        }
        // 2. Closing on a border.
        let mut i = 0;
        while i < end {
            let closing = |i: usize| margin[i] < c.near_border_m && margin[i + 1] < margin[i];
            if !closing(i) {
                i += 1;
                continue;
            }
            let start = i;
            while i < end && closing(i) {
                i += 1;
            }
            drafts.push(away(
                start.saturating_sub(approach / 2),
                i,
                side(start),
                "closing on the border",
            ));
        }
        // 3. Too slow where it was safe.
        let slow_steps = steps_in(p, c.slow_s);
        let slow = |i: usize| speed[i] < c.slow_mps && margin[i] > c.safe_margin_m;
        let mut i = 0;
        while i <= end {
            if !slow(i) {
                i += 1;
                continue;
            }
            let start = i;
            while i <= end && slow(i) {
                i += 1;
            }
            if i - start >= slow_steps {
                drafts.push(Draft {
                    first: start,
                    last: i - 1,
                    feedback: op(self.answers.faster.0, Some(self.answers.faster.1)),
                    note: "too slow where the track was clear",
                });
            }
        }
        // 4. Credit for good, weakly supported driving.
        let good: Vec<bool> = (0..n)
            .map(|i| i <= end && margin[i] > c.safe_margin_m && speed[i] >= c.good_speed_mps)
            .collect();
        drafts.extend(credit_weak_support(p, &good, c.credit_min_steps));
        let drafts = place(drafts, n, n);
        if drafts.is_empty() {
            return (verdict, None);
        }
        (
            verdict,
            Some(annotation_of(
                drafts,
                view,
                self.seed,
                c.selection_jitter_steps,
                &c.name,
                Some(&self.operator_set),
            )),
        )
    }

    /// The teacher's name.
    pub fn name(&self) -> &str {
        &self.config.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::teachers::review::{ReviewPoint, VisibleOutcome};
    use lfd_feedback::{Feedback, shipped_operator_set};
    use lfd_log::Goal;
    use lfd_policy::SupportClass;
    use lfd_task::Task;

    fn straight() -> Track {
        Track::new(
            "t",
            "straight",
            "",
            false,
            1.5,
            vec![[0.0, 0.0], [10.0, 0.0]],
        )
        .expect("track")
    }

    /// A view of a path at 30 Hz through `(x, y)` points, all `support`.
    fn view(points: &[(f64, f64)], support: SupportClass, success: bool) -> ReviewView {
        let path: Vec<ReviewPoint> = points
            .iter()
            .enumerate()
            .map(|(i, &(x_m, y_m))| {
                let next = points.get(i + 1).copied().unwrap_or((x_m + 1e-3, y_m));
                ReviewPoint {
                    step_index: i as u64,
                    time_s: i as f64 / 30.0,
                    x_m,
                    y_m,
                    theta_rad: (next.1 - y_m).atan2(next.0 - x_m),
                    support: Some(support),
                }
            })
            .collect();
        ReviewView {
            log_sha256: "ab".repeat(32),
            episode_id: 1,
            task: "racetrack-ranges".into(),
            goal: Goal {
                x_m: 10.0,
                y_m: 0.0,
                theta_rad: 0.0,
            },
            outcome: VisibleOutcome {
                position_error_m: 0.0,
                heading_error_rad: 0.0,
                success,
                duration_s: path.last().map_or(0.0, |p| p.time_s),
                at_rest: false,
            },
            path,
        }
    }

    /// The teacher of `task` with the shipped set `set`, without jitter.
    fn advisor_on(set: &str, task: &dyn Task) -> TrackAdvisor {
        let ops = shipped_operator_set(set, &task.action_spec()).expect("ops");
        TrackAdvisor::new(
            TrackAdvisorConfig {
                selection_jitter_steps: 0,
                ..TrackAdvisorConfig::for_task(task.name())
            },
            &ops,
            7,
        )
        .expect("advisor")
    }

    /// The simplified racetrack's teacher (Table 7.1).
    fn advisor() -> TrackAdvisor {
        advisor_on("racetrack-table-7-1", &lfd_task::RacetrackRanges::new())
    }

    /// `n` points `step_m` apart along x: on the centreline for the first
    /// `straight` of them, then drifting left by 0.01 m a point.
    fn drift_left(n: u32, step_m: f64, straight: u32) -> Vec<(f64, f64)> {
        (0..n)
            .map(|i| {
                let y = if i < straight {
                    0.0
                } else {
                    0.01 * f64::from(i - straight)
                };
                (step_m * f64::from(i), y)
            })
            .collect()
    }

    fn items(a: &Option<Annotation>) -> Vec<(u64, u64, Feedback)> {
        a.as_ref()
            .map(|a| {
                a.items
                    .iter()
                    .map(|i| match i.segment {
                        lfd_feedback::Segment::Steps { first, last } => {
                            (first, last, i.feedback.clone())
                        }
                        _ => panic!("steps"),
                    })
                    .collect()
            })
            .unwrap_or_default()
    }

    /// On the chapter 6 racetrack the same rules answer with Table 6.1's
    /// operators: a right turn is `rot_static cw`; too slow below 2 m/s.
    #[test]
    fn on_table_6_1_the_answers_are_its_operators() {
        let camera = lfd_task::RacetrackCamera::new();
        let ops = shipped_operator_set("racetrack-table-6-1", &camera.action_spec()).expect("ops");
        assert_eq!(TrackAnswers::for_set(&ops), TrackAnswers::TABLE_6_1);
        let a = advisor_on("racetrack-table-6-1", &camera);
        // 1.2 m/s along the centre for 1 s, then drifting left off.
        let pts = drift_left(90, 0.04, 30);
        let (verdict, ann) = a.review(&view(&pts, SupportClass::Black, false), &straight());
        assert_eq!(verdict, TrackVerdict::LeftTrack);
        let it = items(&ann);
        let op = |n: &str, p: &str| Feedback::Operator {
            name: n.into(),
            param: Some(p.into()),
        };
        assert!(
            it.iter().any(|(_, _, f)| *f == op("rot_static", "cw")),
            "{it:?}"
        );
        assert!(
            it.iter().any(|(_, _, f)| *f == op("tr_static", "inc")),
            "{it:?}"
        );
        // Table 7.1's set keeps its own answers.
        let seven = shipped_operator_set(
            "racetrack-table-7-1",
            &lfd_task::RacetrackRanges::new().action_spec(),
        )
        .expect("ops");
        assert_eq!(TrackAnswers::for_set(&seven), TrackAnswers::TABLE_7_1);
    }

    #[test]
    fn leaving_on_the_left_asks_for_a_right_turn_before_the_exit() {
        // 0.6 m/s along the centre, then drifting left across the inset
        // border (0.45 m from the centre) without turning back.
        let pts = drift_left(120, 0.02, 60);
        let (verdict, a) = advisor().review(&view(&pts, SupportClass::Black, false), &straight());
        assert_eq!(verdict, TrackVerdict::LeftTrack);
        let it = items(&a);
        let exit = pts.iter().position(|p| p.1 > 0.45).expect("exits") as u64;
        let (first, last, fb) = &it[0];
        assert_eq!(
            *fb,
            Feedback::Operator {
                name: "heading_static".into(),
                param: Some("dec".into())
            }
        );
        assert_eq!(*last, exit);
        assert_eq!(*first, exit - 30);
        // Well supported: no credit.
        assert!(it.iter().all(|(_, _, f)| !matches!(f, Feedback::Credit)));
    }

    #[test]
    fn slow_clear_driving_is_sped_up_and_fast_thin_driving_credited() {
        // 0.3 m/s on the centreline for 2 s, then 0.9 m/s for 2 s, all
        // weakly supported.
        let mut pts = Vec::new();
        let mut x = 0.0;
        for i in 0..120 {
            pts.push((x, 0.0));
            x += if i < 60 { 0.01 } else { 0.03 };
        }
        let (verdict, a) = advisor().review(&view(&pts, SupportClass::DarkBlue, true), &straight());
        assert_eq!(verdict, TrackVerdict::Finished);
        let it = items(&a);
        assert_eq!(it.len(), 2, "{it:?}");
        assert_eq!(
            it[0].2,
            Feedback::Operator {
                name: "speed_static".into(),
                param: Some("inc".into())
            }
        );
        assert!(it[0].1 < 62, "{it:?}");
        assert_eq!(it[1].2, Feedback::Credit);
        assert!(it[1].0 >= 59, "{it:?}");
    }
}
