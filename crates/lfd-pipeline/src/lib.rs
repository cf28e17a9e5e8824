//! The offline half of the teach-review-improve loop: applying feedback,
//! fitting, exporting, evaluating in simulation, and declarative pipeline
//! runs that recompute only what changed and end in a report.
//!
//! In: steps datasets (`lfd-dataset`), annotation files and operator sets
//! (`lfd-feedback`), training sets and fit reports (this crate), policy
//! bundles (`lfd-policy`), pipeline files (TOML, `schemas/pipeline.schema.json`).
//! Out: training sets (Parquet, [`trainset`]), fit reports (JSON,
//! [`fit`]), bundles with provenance ([`export`]), evaluation reports
//! ([`eval`]), and for a pipeline run ([`pipeline`]) every stage's outputs
//! with a stamp of the hashes they were made from, and a Markdown report
//! with SVG plots. Called by the `lfd` command (`lfd-cli`): `apply`, `fit`,
//! `export`, `eval`, `pipeline run`.
//!
//! Every output is written to a temporary name and renamed into place; bad
//! input is an [`Error`] naming the file (and line, for text files) and
//! leaves no output; nothing here panics on input, reads the clock into an
//! output, or prints: progress goes through [`pipeline::Progress`], which
//! the command line renders. The same inputs and software version give the
//! same bytes.

#![forbid(unsafe_code)]

pub mod apply;
pub mod dwl;
mod error;
pub mod eval;
pub mod export;
pub mod files;
pub mod fit;
pub mod kinds;
pub mod pipeline;
pub mod sim;
pub mod stats;
pub mod trainset;

pub use error::Error;

/// The software version recorded in outputs (training-set manifests, fit
/// and evaluation reports, bundles): the crate version.
pub const SOFTWARE_VERSION: &str = concat!("lfd-pipeline ", env!("CARGO_PKG_VERSION"));

/// The software version step keys and stamps are made with: the crate
/// version and a fingerprint of the sources of every crate whose code
/// decides what a step computes (simulator, teachers, converter, learner,
/// this crate; see `build.rs`), so that changed code recomputes every step
/// even when no crate version changed. It is kept out of the outputs
/// themselves: a bundle's bytes, and so the hash of a log it is attached
/// to, do not change with code that does not change what is computed.
pub const STAMP_VERSION: &str = concat!(
    "lfd-pipeline ",
    env!("CARGO_PKG_VERSION"),
    "+src.",
    env!("LFD_SOURCE_FINGERPRINT")
);
