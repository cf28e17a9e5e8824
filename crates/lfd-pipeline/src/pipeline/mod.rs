//! `lfd pipeline run`: declarative stages, recomputed only when their
//! inputs, parameters or the software changed, ending in a report.
//!
//! - [`spec`]: the pipeline file (stages, inputs, parameters) and its checks;
//! - [`cache`]: steps keyed by the hashes of their inputs and parameters,
//!   with stamps recording their outputs' hashes;
//! - [`run`]: the stages (demonstrate, convert, train, practice, evaluate,
//!   report) as steps;
//! - [`outputs`]: what stages produce (the records `run` writes and
//!   `report` reads);
//! - [`report`]: Markdown and SVG.

pub mod cache;
pub mod outputs;
pub mod report;
pub mod run;
pub mod schema;
pub mod spec;

pub use run::{NoProgress, Progress, RunSummary, StageOutput, review_view, run_pipeline};
pub use spec::{Pipeline, StageSpec};
