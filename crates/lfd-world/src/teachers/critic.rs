//! The programmed critic of the Binary Critiquing study (thesis 3.2, Fig.
//! 3.4; ALGORITHMS 11): it looks at a ball-interception execution as the
//! review page would draw it, the robot's logged ground path and the ball's
//! path as the robot's sensor reported it (both in the odometry frame), and
//! whether the ball was caught, and answers with an annotation file of
//! critiques only: the segments `lfd_task::ball::critic::critique` flags.
//!
//! Like the feedback teacher it selects segments as a person would, not to
//! the step: each end moves by a seeded number of steps (at most
//! [`BallCriticConfig::selection_jitter_steps`]), the seed mixed with the
//! episode and the drawn path, so the same execution always gets the same
//! answer. It never sees the policy, its dataset or the test starts.

use lfd_feedback::{Annotation, Feedback};
use lfd_task::ball::ball_from_observation;
use lfd_task::ball::critic::{FlagReason, RunView, critique};
use nalgebra::Point2;
use serde::{Deserialize, Serialize};

use crate::Error;
use crate::teachers::feedback::{Draft, annotation_of};
use crate::teachers::review::{ReviewView, VisibleOutcome, drawn_path};
use crate::world::EpisodeResult;

/// How the critic answers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BallCriticConfig {
    /// The teacher name its annotations carry.
    pub name: String,
    /// Largest shift of a segment end, in steps (a person's imprecision).
    pub selection_jitter_steps: u32,
}

impl Default for BallCriticConfig {
    fn default() -> Self {
        Self {
            name: "sim-critic".to_owned(),
            selection_jitter_steps: 3,
        }
    }
}

/// The critic (module documentation).
#[derive(Debug, Clone)]
pub struct BallCritic {
    config: BallCriticConfig,
    seed: u64,
}

impl BallCritic {
    /// A critic with `config`, seeded.
    pub fn new(config: BallCriticConfig, seed: u64) -> Self {
        Self { config, seed }
    }

    /// Its answer to one execution: `None` when nothing is flagged. The
    /// execution must be a ball-interception one with its log (the hash
    /// names it) and its steps' observations.
    pub fn review(&self, result: &EpisodeResult) -> Result<Option<Annotation>, Error> {
        let log = result.log.as_ref().ok_or(Error::NoLog {
            episode_id: result.episode_id,
        })?;
        if result.ball.is_none() {
            return Err(Error::UnsupportedTask {
                task: result.task.clone(),
                reason: "the ball critic reviews ball-interception executions",
            });
        }
        // What the page draws: the logged path, and the ball where the
        // robot's sensor saw it (the observation's distance and bearing).
        // Every step of a ball execution carries its observation.
        let review = ReviewView {
            log_sha256: log.sha256.clone(),
            episode_id: u64::from(result.episode_id),
            task: result.task.clone(),
            goal: result.goal,
            path: drawn_path(result),
            outcome: VisibleOutcome {
                position_error_m: result.position_error_m(),
                heading_error_rad: 0.0,
                success: result.success(),
                duration_s: result.duration_s(),
                at_rest: false,
            },
        };
        let ball: Vec<[f64; 2]> = review
            .path
            .iter()
            .zip(&result.steps)
            .map(|(p, s)| ball_from_observation([p.x_m, p.y_m, p.theta_rad], &s.z))
            .collect::<Option<_>>()
            .ok_or_else(|| Error::UnsupportedTask {
                task: result.task.clone(),
                reason: "the ball critic needs every step's observation",
            })?;
        self.review_drawn(&review, &ball)
    }

    /// Its answer to an execution as the review page draws it: `review`'s
    /// path and outcome, and `ball_m`, the ball where the robot's sensor saw
    /// it at each drawn step (odometry frame, see
    /// [`lfd_task::ball::ball_from_observation`]).
    pub fn review_drawn(
        &self,
        review: &ReviewView,
        ball_m: &[[f64; 2]],
    ) -> Result<Option<Annotation>, Error> {
        if ball_m.len() != review.path.len() {
            return Err(Error::UnsupportedTask {
                task: review.task.clone(),
                reason: "the ball critic needs the ball at every drawn step",
            });
        }
        // A critique names the points that predicted its steps, so the
        // critic looks at the steps a policy predicted (the page draws the
        // others grey: the final stop, a hold).
        let keep: Vec<usize> = (0..review.path.len())
            .filter(|&i| review.path[i].support.is_some())
            .collect();
        let review = &ReviewView {
            path: keep.iter().map(|&i| review.path[i]).collect(),
            ..review.clone()
        };
        let robot: Vec<Point2<f64>> = review
            .path
            .iter()
            .map(|p| Point2::new(p.x_m, p.y_m))
            .collect();
        let heading: Vec<f64> = review.path.iter().map(|p| p.theta_rad).collect();
        let ball: Vec<Point2<f64>> = keep
            .iter()
            .map(|&i| Point2::new(ball_m[i][0], ball_m[i][1]))
            .collect();
        let view = RunView {
            robot_m: &robot,
            heading_rad: &heading,
            ball_m: &ball,
            intercepted: review.outcome.success,
        };
        let flags = critique(&view).map_err(|source| Error::Task {
            what: "critiquing an execution",
            source,
        })?;
        if flags.is_empty() {
            return Ok(None);
        }
        let drafts = flags
            .iter()
            .map(|f| Draft {
                first: f.first,
                last: f.last,
                feedback: Feedback::Critique,
                note: match f.reason {
                    FlagReason::Loop => "looped without gaining on the ball",
                    FlagReason::DistanceGrows => "fell behind the ball",
                },
            })
            .collect();
        Ok(Some(annotation_of(
            drafts,
            review,
            self.seed,
            self.config.selection_jitter_steps,
            &self.config.name,
            None,
        )))
    }
}
