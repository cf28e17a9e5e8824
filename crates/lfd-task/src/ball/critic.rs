//! The programmed critic of the Binary Critiquing study (thesis 3.2.1.2,
//! Fig. 3.4, lines 652-657; ALGORITHMS 11): it sees what the review page
//! shows of a ball-interception run, the robot's and the ball's ground paths
//! and whether the ball was intercepted, and flags the segments a person
//! would point at as poor. Critique only: it never corrects and never
//! credits, as in BC.
//!
//! Two kinds of segment are flagged (ARCHITECTURE.md, "The ball-interception
//! and trajectory studies: set-up"):
//! - a *loop*: a stretch over which the robot's heading turns through more
//!   than pi in one direction while the robot gains nothing on the ball (the
//!   robot-ball distance at its end is not below the one at its start). The
//!   thesis's Fig. 3.4 flags such a loop in a run that did intercept, so
//!   loops are flagged on every run;
//! - on a run that missed, a stretch of at least [`MIN_GROWING_STEPS`]
//!   consecutive steps over which the robot-ball distance grows at every
//!   step (the robot falls behind the ball).
//!
//! Overlapping or touching segments are merged; a merged segment that holds
//! a loop is reported as a loop. Nothing here reads a policy, a dataset or a
//! test set.

use nalgebra::Point2;

use crate::angle::angle_difference;
use crate::{Error, check_finite};

use super::BallInterception;

/// Shortest stretch of growing robot-ball distance the critic flags, in
/// steps (1/6 s at 30 Hz). Project choice: the thesis gives no threshold;
/// shorter blips are not what a person points at on a ground-path plot.
pub const MIN_GROWING_STEPS: usize = 5;

/// Heading turned within a loop, rad: more than a half turn.
pub const LOOP_TURN_RAD: f64 = std::f64::consts::PI;

/// What the review page shows of one run: per step, the robot's ground
/// position and heading and the ball's ground position (the same frame),
/// and the run's outcome.
#[derive(Debug, Clone, Copy)]
pub struct RunView<'a> {
    /// Robot position at each step, m.
    pub robot_m: &'a [Point2<f64>],
    /// Robot heading at each step, rad.
    pub heading_rad: &'a [f64],
    /// Ball position at each step, m.
    pub ball_m: &'a [Point2<f64>],
    /// Whether the ball was intercepted.
    pub intercepted: bool,
}

/// Why a segment was flagged.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FlagReason {
    /// The robot looped without gaining on the ball.
    Loop,
    /// The robot fell behind the ball.
    DistanceGrows,
}

/// A flagged segment: steps `first..=last` of the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Flag {
    /// First flagged step.
    pub first: usize,
    /// Last flagged step (inclusive).
    pub last: usize,
    /// Why.
    pub reason: FlagReason,
}

/// The critic's flags for a run, in step order. The three per-step series
/// must have the same length and finite values; otherwise an error names
/// the field.
pub fn critique(view: &RunView<'_>) -> Result<Vec<Flag>, Error> {
    let n = view.robot_m.len();
    if view.heading_rad.len() != n || view.ball_m.len() != n {
        return Err(Error::MissingContext {
            task: BallInterception::NAME,
            field: "review view: robot, heading and ball series of one length",
        });
    }
    let mut distance_m = Vec::with_capacity(n);
    for ((robot, heading), ball) in view.robot_m.iter().zip(view.heading_rad).zip(view.ball_m) {
        for (field, value) in [
            ("review.robot_x_m", robot.x),
            ("review.robot_y_m", robot.y),
            ("review.heading_rad", *heading),
            ("review.ball_x_m", ball.x),
            ("review.ball_y_m", ball.y),
        ] {
            check_finite(BallInterception::NAME, field, value)?;
        }
        distance_m.push((ball - robot).norm());
    }
    // Heading unwrapped along the run: the turn between two steps is the
    // wrapped difference, summed.
    let mut turned_rad = Vec::with_capacity(n);
    let mut total = 0.0;
    for k in 0..n {
        if k > 0 {
            total += angle_difference(view.heading_rad[k], view.heading_rad[k - 1]);
        }
        turned_rad.push(total);
    }
    let mut flags = Vec::new();
    for i in 0..n {
        let end = (i + 1..n).find(|&j| (turned_rad[j] - turned_rad[i]).abs() > LOOP_TURN_RAD);
        if let Some(j) = end
            && distance_m[j] >= distance_m[i]
        {
            flags.push(Flag {
                first: i,
                last: j,
                reason: FlagReason::Loop,
            });
        }
    }
    if !view.intercepted {
        let mut k = 1;
        while k < n {
            if distance_m[k] > distance_m[k - 1] {
                let start = k - 1;
                while k < n && distance_m[k] > distance_m[k - 1] {
                    k += 1;
                }
                if k - 1 - start >= MIN_GROWING_STEPS {
                    flags.push(Flag {
                        first: start,
                        last: k - 1,
                        reason: FlagReason::DistanceGrows,
                    });
                }
            } else {
                k += 1;
            }
        }
    }
    Ok(merge(flags))
}

/// Merges overlapping or touching flags (a merged flag holding a loop is a
/// loop), in step order.
fn merge(mut flags: Vec<Flag>) -> Vec<Flag> {
    flags.sort_by_key(|f| (f.first, f.last));
    let mut out: Vec<Flag> = Vec::with_capacity(flags.len());
    for f in flags {
        match out.last_mut() {
            Some(m) if f.first <= m.last + 1 => {
                m.last = m.last.max(f.last);
                if f.reason == FlagReason::Loop {
                    m.reason = FlagReason::Loop;
                }
            }
            _ => out.push(f),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{PI, TAU};

    fn view<'a>(
        robot: &'a [Point2<f64>],
        heading: &'a [f64],
        ball: &'a [Point2<f64>],
        intercepted: bool,
    ) -> RunView<'a> {
        RunView {
            robot_m: robot,
            heading_rad: heading,
            ball_m: ball,
            intercepted,
        }
    }

    /// A straight approach that closes on a still ball: nothing to flag.
    #[test]
    fn a_direct_approach_is_not_flagged() {
        let robot: Vec<_> = (0..30).map(|k| Point2::new(0.05 * k as f64, 0.0)).collect();
        let heading = vec![0.0; 30];
        let ball = vec![Point2::new(2.0, 0.0); 30];
        assert_eq!(
            critique(&view(&robot, &heading, &ball, false)).expect("critique"),
            vec![]
        );
    }

    /// A full circle of radius 0.3 m around a point 2 m from a still ball,
    /// then a straight approach: the circle is flagged as a loop, on an
    /// intercepting run too (Fig. 3.4), and the approach is not.
    #[test]
    fn a_loop_is_flagged_even_when_the_ball_is_intercepted() {
        let mut robot = Vec::new();
        let mut heading = Vec::new();
        for k in 0..=40 {
            let a = TAU * k as f64 / 40.0;
            robot.push(Point2::new(0.3 * a.sin(), 0.3 - 0.3 * a.cos()));
            heading.push(crate::angle::wrap_angle(a));
        }
        for k in 1..=20 {
            robot.push(Point2::new(0.09 * k as f64, 0.0));
            heading.push(0.0);
        }
        let ball = vec![Point2::new(1.8, 0.0); robot.len()];
        for intercepted in [true, false] {
            let flags = critique(&view(&robot, &heading, &ball, intercepted)).expect("critique");
            assert_eq!(flags.len(), 1, "{flags:?}");
            assert_eq!(flags[0].reason, FlagReason::Loop);
            assert!(
                flags[0].first <= 1 && (20..=40).contains(&flags[0].last),
                "{flags:?}"
            );
            assert!(flags[0].last < 41, "the approach is not flagged: {flags:?}");
        }
    }

    /// A turn of more than pi while the robot-ball distance shrinks is no
    /// loop: the robot turns in place through 1.2 pi while the ball rolls
    /// towards it. Driving away and turning back is one (the robot ends
    /// farther from the ball than it started).
    #[test]
    fn a_turn_is_a_loop_only_when_nothing_is_gained() {
        let n = 30;
        let robot = vec![Point2::new(1.0, 1.0); n];
        let heading: Vec<_> = (0..n)
            .map(|k| crate::angle::wrap_angle(1.2 * PI * k as f64 / (n - 1) as f64))
            .collect();
        let ball: Vec<_> = (0..n)
            .map(|k| Point2::new(4.0 - 0.03 * k as f64, 1.0))
            .collect();
        assert_eq!(
            critique(&view(&robot, &heading, &ball, false)).expect("critique"),
            vec![]
        );
        let mut robot = Vec::new();
        let mut heading = Vec::new();
        for k in 0..10 {
            robot.push(Point2::new(-0.05 * k as f64, 0.0));
            heading.push(PI);
        }
        for k in 1..=10 {
            let a = PI * k as f64 / 10.0;
            robot.push(Point2::new(-0.45 - 0.1 * a.sin(), -0.1 + 0.1 * a.cos()));
            heading.push(crate::angle::wrap_angle(PI + a + 0.01));
        }
        let ball = vec![Point2::new(3.0, -0.2); robot.len()];
        let flags = critique(&view(&robot, &heading, &ball, true)).expect("critique");
        assert_eq!(
            flags,
            vec![Flag {
                first: 0,
                last: 19,
                reason: FlagReason::Loop
            }]
        );
    }

    /// A miss where the ball rolls away faster than the robot follows: the
    /// growing stretch is flagged, a blip shorter than the minimum is not,
    /// and an intercepting run gets no distance flags.
    #[test]
    fn falling_behind_is_flagged_on_a_miss_only() {
        let n = 40;
        let robot: Vec<_> = (0..n).map(|k| Point2::new(0.02 * k as f64, 0.0)).collect();
        let heading = vec![0.0; n];
        // Closing for 10 steps, a 3-step blip away, closing for 7, then the
        // ball runs off for the remaining 20 steps.
        let mut d = 2.0;
        let mut ball = Vec::new();
        for (k, r) in robot.iter().enumerate() {
            if k > 0 {
                d += match k {
                    1..=10 => -0.05,
                    11..=13 => 0.01,
                    14..=19 => -0.05,
                    _ => 0.05,
                };
            }
            ball.push(Point2::new(r.x + d, 0.0));
        }
        let flags = critique(&view(&robot, &heading, &ball, false)).expect("critique");
        assert_eq!(
            flags,
            vec![Flag {
                first: 19,
                last: n - 1,
                reason: FlagReason::DistanceGrows
            }]
        );
        assert_eq!(
            critique(&view(&robot, &heading, &ball, true)).expect("critique"),
            vec![]
        );
    }

    #[test]
    fn malformed_views_are_errors() {
        let robot = [Point2::new(0.0, 0.0), Point2::new(0.1, 0.0)];
        let ball = [Point2::new(1.0, 0.0)];
        assert!(critique(&view(&robot, &[0.0, 0.0], &ball, false)).is_err());
        let ball = [Point2::new(1.0, 0.0), Point2::new(f64::NAN, 0.0)];
        let e = critique(&view(&robot, &[0.0, 0.0], &ball, false)).expect_err("refused");
        assert!(e.to_string().contains("review.ball_x_m"), "{e}");
        assert_eq!(
            critique(&view(&[], &[], &[], false)).expect("critique"),
            vec![]
        );
    }

    #[test]
    fn touching_flags_merge_into_a_loop() {
        let flags = merge(vec![
            Flag {
                first: 5,
                last: 9,
                reason: FlagReason::DistanceGrows,
            },
            Flag {
                first: 0,
                last: 4,
                reason: FlagReason::Loop,
            },
            Flag {
                first: 20,
                last: 25,
                reason: FlagReason::DistanceGrows,
            },
        ]);
        assert_eq!(
            flags,
            vec![
                Flag {
                    first: 0,
                    last: 9,
                    reason: FlagReason::Loop
                },
                Flag {
                    first: 20,
                    last: 25,
                    reason: FlagReason::DistanceGrows
                }
            ]
        );
    }

    proptest::proptest! {
        /// On any finite run the flags are in order, disjoint, within the
        /// run, and a run that intercepted carries loops only.
        #[test]
        fn flags_are_ordered_disjoint_and_in_range(
            steps in proptest::collection::vec(
                (0.0..5.0f64, 0.0..5.0f64, -PI..PI, 0.0..5.0f64, 0.0..5.0f64),
                0..80,
            ),
            intercepted in proptest::bool::ANY,
        ) {
            let robot: Vec<_> = steps.iter().map(|s| Point2::new(s.0, s.1)).collect();
            let heading: Vec<_> = steps.iter().map(|s| s.2).collect();
            let ball: Vec<_> = steps.iter().map(|s| Point2::new(s.3, s.4)).collect();
            let flags = critique(&view(&robot, &heading, &ball, intercepted)).expect("critique");
            for f in &flags {
                proptest::prop_assert!(f.first <= f.last && f.last < steps.len());
                proptest::prop_assert!(!intercepted || f.reason == FlagReason::Loop);
            }
            for w in flags.windows(2) {
                proptest::prop_assert!(w[0].last + 1 < w[1].first);
            }
        }
    }
}
