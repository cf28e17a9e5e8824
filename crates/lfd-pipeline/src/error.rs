//! The crate's one error type. Every variant names the file it is about (and
//! the line, where the input is a text file), so a printed message is enough
//! to act on.

use std::path::PathBuf;

/// Why an offline stage or a pipeline run failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system call on a file failed.
    #[error("{}: {action}: {}", .path.display(), lfd_fs::describe_io(.source))]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`open`, `read`, `rename into place`).
        action: &'static str,
        /// The OS error.
        source: std::io::Error,
    },
    /// A file could not be read or written safely: an output that is one of
    /// the inputs, an input that is not a regular file or is too large, a
    /// failed write (the message names the output, never its temporary,
    /// and says when the disk is full).
    #[error(transparent)]
    File(#[from] lfd_fs::Error),
    /// Converting logs or reading a steps dataset failed (the error names the file).
    #[error(transparent)]
    Dataset(#[from] lfd_dataset::Error),
    /// An annotation or operator-set file is invalid, or does not fit the
    /// execution it is applied to (the error names the file and line).
    #[error(transparent)]
    Feedback(#[from] lfd_feedback::Error),
    /// The policy core refused something (fit, bundle read or write).
    #[error("{}: {what}: {source}", .path.display())]
    Policy {
        /// The file the policy was built from or read from.
        path: PathBuf,
        /// What was being done.
        what: &'static str,
        /// The policy core's error.
        source: lfd_policy::Error,
    },
    /// A task name is unknown or the task refused a state.
    #[error("{}: {source}", .path.display())]
    Task {
        /// The file naming the task.
        path: PathBuf,
        /// The task's error.
        source: lfd_task::Error,
    },
    /// A Parquet or Arrow call failed.
    #[error("{}: parquet: {message}", .path.display())]
    Parquet {
        /// The file.
        path: PathBuf,
        /// The library's explanation.
        message: String,
    },
    /// A file is not the kind of file expected (training set, fit report,
    /// bundle, eval report), or its content is inconsistent.
    #[error("{}: {reason}", .path.display())]
    BadInput {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// An annotation names a log (or an episode of it) that none of the
    /// datasets given holds.
    #[error("{at}: {reason}")]
    AnnotationTarget {
        /// `file:line` of the annotation's `log_sha256` or `episode` line.
        at: String,
        /// What is missing, with what the datasets do hold.
        reason: String,
    },
    /// Two inputs disagree (tasks, dimensions, a fit made for another
    /// training set).
    #[error("{}: {reason}", .path.display())]
    Mismatch {
        /// The file that does not fit.
        path: PathBuf,
        /// How.
        reason: String,
    },
    /// A pipeline file is invalid.
    #[error("{at}: {reason}")]
    Pipeline {
        /// `file:line` (or the file alone).
        at: String,
        /// What is wrong.
        reason: String,
    },
    /// The simulator refused a configuration.
    #[error("simulator: {0}")]
    Sim(String),
}

impl Error {
    pub(crate) fn io(path: &std::path::Path, action: &'static str, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            action,
            source,
        }
    }

    pub(crate) fn bad(path: &std::path::Path, reason: impl Into<String>) -> Self {
        Self::BadInput {
            path: path.to_path_buf(),
            reason: reason.into(),
        }
    }

    pub(crate) fn policy(
        path: &std::path::Path,
        what: &'static str,
        source: lfd_policy::Error,
    ) -> Self {
        Self::Policy {
            path: path.to_path_buf(),
            what,
            source,
        }
    }

    pub(crate) fn parquet(path: &std::path::Path, e: impl std::fmt::Display) -> Self {
        Self::Parquet {
            path: path.to_path_buf(),
            message: e.to_string(),
        }
    }
}
