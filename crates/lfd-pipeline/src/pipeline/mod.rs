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
//! - [`seeds`]: multi-seed studies (a study run once per seed set, side by
//!   side or sharded across jobs) and their report across seed sets.

pub mod cache;
pub mod outputs;
pub mod report;
pub mod run;
pub mod schema;
pub mod seeds;
pub mod spec;

pub use run::{
    EvalEntry, NoProgress, Progress, RunSummary, StageOutput, ball_review_view, review_view,
    run_pipeline,
};
pub use seeds::{Shard, report_seed_sets, run_seed_sets};
pub use spec::{Pipeline, StageSpec};
