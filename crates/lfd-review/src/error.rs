//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong loading a review, serving it, or saving an
/// annotation. Each variant names the file (or address) and the reason.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}: cannot {action}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What was being done (`read`, `write`, `rename`, ...).
        action: &'static str,
        /// The system's reason.
        source: std::io::Error,
    },
    /// The input is neither an MCAP log nor a Parquet steps dataset, or
    /// holds nothing to review.
    #[error("{}: {reason}", path.display())]
    NotReviewable {
        /// The input.
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// A file could not be read or written safely (not a regular file,
    /// too large, or an I/O error), as [`lfd_fs`] says it.
    #[error(transparent)]
    File(#[from] lfd_fs::Error),
    /// Reading or converting a dataset failed.
    #[error(transparent)]
    Dataset(#[from] lfd_dataset::Error),
    /// Reading a log failed.
    #[error(transparent)]
    Log(#[from] lfd_log::LogError),
    /// The task is unknown, or its observation failed.
    #[error("{}: {source}", path.display())]
    Task {
        /// The input that named the task.
        path: PathBuf,
        /// The task crate's error.
        source: lfd_task::Error,
    },
    /// The policy bundle is unreadable or is for another task.
    #[error("{}: {source}", path.display())]
    Bundle {
        /// The bundle (or the log it is attached to).
        path: PathBuf,
        /// The policy core's reason.
        source: lfd_policy::Error,
    },
    /// An operator set or annotation check failed.
    #[error(transparent)]
    Feedback(#[from] lfd_feedback::Error),
    /// The requested episode is not an execution of the input.
    #[error("{}: no execution episode {episode} (executions: {known})", path.display())]
    UnknownEpisode {
        /// The input.
        path: PathBuf,
        /// The episode asked for.
        episode: u64,
        /// The execution episodes present.
        known: String,
    },
    /// The server could not listen.
    #[error("cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: String,
        /// The system's reason.
        source: std::io::Error,
    },
}

impl Error {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: &'static str,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action,
            source,
        }
    }

    pub(crate) fn not_reviewable(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::NotReviewable {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
