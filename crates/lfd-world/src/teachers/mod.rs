//! Programmed teachers (ALGORITHMS section 11): demonstration teachers
//! that drive through the teleoperation interface a person uses (to a goal,
//! or through a trajectory study's subgoals), a feedback teacher that answers from what the review page shows, the
//! trajectory study's advisor and the ball study's critic. None
//! is allowed anything a person does not have.

pub mod advisor;
pub mod critic;
pub mod demonstration;
pub mod feedback;
pub mod review;
pub mod subgoal;
pub mod track;
pub mod track_advisor;
