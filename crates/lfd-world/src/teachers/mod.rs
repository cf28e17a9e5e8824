//! Programmed teachers (ALGORITHMS section 11): a demonstration teacher
//! that drives through the teleoperation interface a person uses, and a
//! feedback teacher that answers from what the review page shows. Neither
//! is allowed anything a person does not have.

pub mod demonstration;
pub mod feedback;
pub mod review;
