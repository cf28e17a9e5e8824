//! Teacher feedback on executions, as pure functions: annotation files, the
//! advice-operator language, and what feedback does to the training data.
//!
//! In: annotation files as text ([`AnnotationFile::parse`]), operator-set
//! files as text compiled against a task's action spec, each stating its
//! [`Constraint`] ([`OperatorSet::parse`], or the shipped Tables 5.1 and
//! 5.3 through [`shipped_operator_set`] / [`default_operator_set`]), and executed
//! episodes ([`ExecutionTrace`]: per step the state, `z`, `a` and the
//! runtime's prediction record). Out: a [`FeedbackBatch`] per annotation,
//! holding critique-scale updates of the predicting points (Binary
//! Critiquing) and new points (positive credit added unchanged, advice
//! corrections synthesized by operators), each with a stable id derived
//! from its origin and a record of the annotation, item and step it came
//! from; plus FPS routing ([`FpsRouter`]) and DWL source assignment
//! ([`DwlSource`]) for policies with several datasets, and a canonical
//! annotation writer ([`Annotation::to_toml`]) for the review page and the
//! programmed teacher. Called by `lfd apply` and the pipeline (offline), by
//! the simulator's programmed teachers, and by the review page.
//!
//! Method and parameters: ALGORITHMS.md sections 4-9 (thesis chapters 3-7);
//! the readings adopted where the thesis leaves room are documented on the
//! items concerned ([`operators`] module, [`FeedbackSession`]).
//!
//! Coupling to `lfd-policy` is limited to its point vocabulary
//! ([`lfd_policy::SourceKind`], [`lfd_policy::PointMeta`]), its critique
//! update ([`lfd_policy::Dataset::apply_critique`] with
//! [`lfd_policy::CritiqueParams`]) and its FPS routing rule
//! ([`lfd_policy::fps_route`]), so that feedback lands in datasets exactly
//! as the policy core defines them.
//!
//! This crate does no I/O, reads no clock, starts no thread, draws no
//! random number and never panics on input: the same inputs give the same
//! output, in the same order, with the same ids and values, and bad input
//! is an [`Error`] naming the file and line (or the trace step) and the
//! reason, with nothing produced.

#![forbid(unsafe_code)]

mod annotation;
mod apply;
mod error;
mod ids;
pub mod operators;
mod routing;
pub mod schema;
mod shipped;
mod trace;

pub use annotation::{
    ANNOTATION_VERSION, Annotation, AnnotationFile, ExecutionRef, Feedback, Item, Segment,
};
pub use apply::{CritiqueUpdate, FeedbackBatch, FeedbackSession, NewPoint, PointOrigin};
pub use error::{Error, Location};
pub use ids::{demonstration_point_id, feedback_point_id, sha256_hex};
pub use operators::{
    ALPHA, BETA, BaselineKind, Constraint, OPERATOR_SET_VERSION, OperatorInfo, OperatorKind,
    OperatorSet, constrain_action,
};
pub use routing::{
    DWL_CORRECTION, DWL_DEMONSTRATION, DWL_POSITIVE_CREDIT, DwlSource, FPS_FEEDBACK_PREFIX,
    FpsRouter, FpsSubPolicy, fps_feedback_name,
};
pub use shipped::{
    SHIPPED_OPERATOR_SETS, ShippedOperatorSet, default_operator_set, default_operator_set_name,
    shipped_operator_set,
};
pub use trace::{ExecutionStep, ExecutionTrace, PredictionInfo};
