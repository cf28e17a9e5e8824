//! The one error type of the crate. Every variant names the file it is about
//! and says why, so a message printed by a binary is enough to act on.

use std::io;
use std::path::PathBuf;

/// Why a log could not be written, read, recovered, imported or exported.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// An operating-system call on a file failed.
    #[error("{}: {action}: {}", .path.display(), lfd_fs::describe_io(.source))]
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing ("create", "read", "rename to ...").
        action: String,
        /// The OS error.
        source: io::Error,
    },
    /// The MCAP writer refused or failed.
    #[error("{}: writing MCAP: {}", .path.display(), describe_mcap(.source))]
    Write {
        /// The file being written.
        path: PathBuf,
        /// The MCAP library's error.
        source: mcap::McapError,
    },
    /// The bytes are not (or no longer) a well-formed MCAP file.
    #[error("{}", corrupt_text(.path, *.offset, .reason))]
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
    /// A file-safety refusal or an I/O error from `lfd-fs` (an output that
    /// is an input, an input that is not a regular file, a full disk).
    #[error(transparent)]
    File(#[from] lfd_fs::Error),
    /// A caller asked for something the log conventions do not allow.
    #[error("{}: {reason}", .path.display())]
    Usage {
        /// The file.
        path: PathBuf,
        /// What was refused and why.
        reason: String,
    },
}

/// "PATH: REASON" for a file that is not MCAP at all (offset 0), else
/// "PATH: unreadable MCAP at or before byte N: REASON" (a streaming reader
/// knows how far it read, not where in that read the damage is).
fn corrupt_text(path: &std::path::Path, offset: u64, reason: &str) -> String {
    if offset == 0 {
        format!("{}: {reason}", path.display())
    } else {
        format!(
            "{}: unreadable MCAP at or before byte {offset}: {reason}",
            path.display()
        )
    }
}

/// An MCAP library error in words; an I/O error without "(os error N)" and
/// a full disk said plainly.
fn describe_mcap(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => lfd_fs::describe_io(io),
        other => other.to_string(),
    }
}

impl LogError {
    /// Whether this error is a full disk (or an exceeded quota).
    pub fn is_disk_full(&self) -> bool {
        match self {
            Self::Io { source, .. } => lfd_fs::is_disk_full(source),
            Self::Write {
                source: mcap::McapError::Io(source),
                ..
            } => lfd_fs::is_disk_full(source),
            Self::File(e) => e.is_disk_full(),
            _ => false,
        }
    }

    /// Whether this error is a closed pipe on the output (`lfd log ... |
    /// head`): the reader went away, which is not a failure.
    pub fn is_broken_pipe(&self) -> bool {
        match self {
            Self::Io { source, .. } => source.kind() == io::ErrorKind::BrokenPipe,
            _ => false,
        }
    }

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
