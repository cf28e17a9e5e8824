//! The one error type of the crate. Every variant names the file it is about
//! and says why, so a message printed by a binary is enough to act on.

use std::io;
use std::path::PathBuf;

/// Why a log could not be written, read, recovered, imported or exported.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// An operating-system call on a file failed.
    #[error("{}: {action}: {source}", .path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing ("create", "read", "rename to ...").
        action: String,
        /// The OS error.
        source: io::Error,
    },
    /// The MCAP writer refused or failed.
    #[error("{}: writing MCAP: {source}", .path.display())]
    Write {
        /// The file being written.
        path: PathBuf,
        /// The MCAP library's error.
        source: mcap::McapError,
    },
    /// The bytes are not (or no longer) a well-formed MCAP file.
    #[error("{}: unreadable MCAP at byte {offset}: {reason}", .path.display())]
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Byte offset at or near the problem.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// One message could not be decoded; reading can go on past it.
    #[error("{}: message on {channel} at log time {time_ns} ns: {reason}", .path.display())]
    BadMessage {
        /// The file.
        path: PathBuf,
        /// The channel topic (or `#id` when the channel is unknown).
        channel: String,
        /// The message's log time (ns).
        time_ns: u64,
        /// What is wrong.
        reason: String,
    },
    /// The `lfd` metadata record is missing or malformed.
    #[error("{}: metadata: {reason}", .path.display())]
    Metadata {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A crashed recording's `.partial` file is in the way.
    #[error(
        "{}: {} already exists: an earlier recording did not finish; run `lfd log recover` on it or remove it",
        .path.display(), .partial.display()
    )]
    PartialExists {
        /// The log that was to be created.
        path: PathBuf,
        /// The leftover partial file.
        partial: PathBuf,
    },
    /// A caller asked for something the log conventions do not allow.
    #[error("{}: {reason}", .path.display())]
    Usage {
        /// The file.
        path: PathBuf,
        /// What was refused and why.
        reason: String,
    },
}

impl LogError {
    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: impl Into<String>,
        source: io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action: action.into(),
            source,
        }
    }

    pub(crate) fn usage(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Usage {
            path: path.into(),
            reason: reason.into(),
        }
    }
}
