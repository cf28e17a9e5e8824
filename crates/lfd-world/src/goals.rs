//! Goals of the spatial-positioning study (thesis 5.3.1.3; ALGORITHMS 10.3).
//!
//! The robot starts every episode at the origin of its odometry frame,
//! facing +x; goals are poses in that frame (what `/episode` records and
//! the dataset converter computes observations against).
//!
//! Bounds. The thesis draws practice and test goals "uniformly within the
//! bounds of the demonstration dataset" and prints
//! `x ~ U(2.1, 2.4)`, `y ~ U(-1.9, 2.1)`, `theta ~ U(-1.0, 2.1)`. A 0.3 m
//! wide x range next to a 4 m wide y range is almost certainly a typo
//! (ALGORITHMS 10.3). Adopted here ([`GoalBounds::POSITIONING`]):
//! `x in [1.0, 2.4] m` (the printed upper bound kept, the lower one widened
//! so every goal is still at least 1 m ahead of the start), and the y and
//! theta ranges as printed. The five demonstration goals
//! ([`DEMONSTRATION_GOALS`]) span exactly these bounds, so the bounds are
//! those "of the demonstration dataset" by construction.
//!
//! Goal sets are drawn from a seed and a [`GoalSetKind`]: the kind selects
//! an independent stream, so a practice set, a development set and a test
//! set never coincide, even when a pipeline gives them the same seed number.
//! Only a development set may be used to calibrate a choice; a test set
//! chooses nothing.

use lfd_log::Goal;
use serde::{Deserialize, Serialize};

use lfd_rmp_sim::SeededRng;

/// An axis-aligned box of goal poses.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GoalBounds {
    /// x range [lo, hi] (m).
    pub x_m: [f64; 2],
    /// y range [lo, hi] (m).
    pub y_m: [f64; 2],
    /// Heading range [lo, hi] (rad).
    pub theta_rad: [f64; 2],
}

impl GoalBounds {
    /// The bounds adopted for the positioning study (module documentation).
    pub const POSITIONING: Self = Self {
        x_m: [1.0, 2.4],
        y_m: [-1.9, 2.1],
        theta_rad: [-1.0, 2.1],
    };

    /// Whether `goal` lies inside (bounds included).
    pub fn contains(&self, goal: &Goal) -> bool {
        let inside = |v: f64, r: [f64; 2]| v >= r[0] && v <= r[1];
        inside(goal.x_m, self.x_m)
            && inside(goal.y_m, self.y_m)
            && inside(goal.theta_rad, self.theta_rad)
    }

    /// The smallest box holding every goal (`None` for no goal).
    pub fn enclosing(goals: &[Goal]) -> Option<Self> {
        let first = goals.first()?;
        let mut b = Self {
            x_m: [first.x_m; 2],
            y_m: [first.y_m; 2],
            theta_rad: [first.theta_rad; 2],
        };
        for g in goals {
            b.x_m = [b.x_m[0].min(g.x_m), b.x_m[1].max(g.x_m)];
            b.y_m = [b.y_m[0].min(g.y_m), b.y_m[1].max(g.y_m)];
            b.theta_rad = [
                b.theta_rad[0].min(g.theta_rad),
                b.theta_rad[1].max(g.theta_rad),
            ];
        }
        Some(b)
    }

    /// `count` goals drawn uniformly and independently in the box from
    /// `seed` and the set's kind.
    pub fn sample(&self, kind: GoalSetKind, seed: u64, count: usize) -> Vec<Goal> {
        let mut rng = SeededRng::new(seed, kind.stream());
        (0..count)
            .map(|_| Goal {
                x_m: rng.uniform(self.x_m[0], self.x_m[1]),
                y_m: rng.uniform(self.y_m[0], self.y_m[1]),
                theta_rad: rng.uniform(self.theta_rad[0], self.theta_rad[1]),
            })
            .collect()
    }
}

/// Which set a goal belongs to; each kind draws from its own stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalSetKind {
    /// Goals of practice runs (executions that receive feedback, or extra
    /// demonstrations).
    Practice,
    /// Goals of the test set (never advised, never used to choose anything).
    Test,
    /// Goals of a development set: the only goals a study may calibrate a
    /// set-up choice on (issue 12, item 5). Neither practice nor test.
    Dev,
}

impl GoalSetKind {
    fn stream(self) -> u64 {
        match self {
            Self::Practice => 0x7072_6163, // "prac"
            Self::Test => 0x7465_7374,     // "test"
            Self::Dev => 0x6465_7673,      // "devs"
        }
    }
}

/// Seed of the practice set when a study names none (pipelines fix their own).
pub const DEFAULT_PRACTICE_SEED: u64 = 20_090_501;
/// Seed of the test set when a study names none.
pub const DEFAULT_TEST_SEED: u64 = 20_090_502;
/// Size of the thesis's test set.
pub const TEST_SET_SIZE: usize = 25;

/// The five goals the baseline demonstrations drive to. Together they span
/// [`GoalBounds::POSITIONING`] exactly: straight ahead, near and far on the
/// left, near and far on the right, with headings from -1.0 to 2.1 rad.
pub const DEMONSTRATION_GOALS: [Goal; 5] = [
    Goal {
        x_m: 2.4,
        y_m: 0.1,
        theta_rad: 0.3,
    },
    Goal {
        x_m: 1.0,
        y_m: 2.1,
        theta_rad: 2.1,
    },
    Goal {
        x_m: 2.2,
        y_m: 1.6,
        theta_rad: 0.9,
    },
    Goal {
        x_m: 1.2,
        y_m: -1.9,
        theta_rad: -1.0,
    },
    Goal {
        x_m: 2.4,
        y_m: -1.2,
        theta_rad: 0.0,
    },
];

/// The order of the nine baseline demonstrations (thesis: 5 goals "with
/// some repeat demonstrations for a total of 9"): indices into
/// [`DEMONSTRATION_GOALS`], every goal once, then the four off-axis goals
/// again.
pub const BASELINE_DEMONSTRATION_ORDER: [usize; 9] = [0, 1, 2, 3, 4, 1, 3, 2, 4];

/// The nine baseline demonstration goals, in order.
pub fn baseline_demonstration_goals() -> Vec<Goal> {
    BASELINE_DEMONSTRATION_ORDER
        .iter()
        .map(|&i| DEMONSTRATION_GOALS[i])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn demonstration_goals_span_the_adopted_bounds() {
        let b = GoalBounds::enclosing(&DEMONSTRATION_GOALS).expect("goals");
        assert_eq!(b, GoalBounds::POSITIONING);
        assert_eq!(baseline_demonstration_goals().len(), 9);
    }

    #[test]
    fn sets_are_seeded_inside_and_independent_by_kind() {
        let b = GoalBounds::POSITIONING;
        let practice = b.sample(GoalSetKind::Practice, 7, 50);
        let test = b.sample(GoalSetKind::Test, 7, 25);
        let dev = b.sample(GoalSetKind::Dev, 7, 25);
        assert_eq!(practice, b.sample(GoalSetKind::Practice, 7, 50));
        assert!(
            practice
                .iter()
                .chain(&test)
                .chain(&dev)
                .all(|g| b.contains(g))
        );
        assert!(practice.iter().all(|p| !test.contains(p)));
        assert!(
            dev.iter()
                .all(|d| !test.contains(d) && !practice.contains(d))
        );
        assert_ne!(practice, b.sample(GoalSetKind::Practice, 8, 50));
        // The first 25 of 50 are the 25 of a smaller draw.
        assert_eq!(b.sample(GoalSetKind::Practice, 7, 25)[..], practice[..25]);
    }
}
