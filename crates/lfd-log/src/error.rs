//! The one error type of the crate. Every variant names the file it is about
//! and says why, so a message printed by a binary is enough to act on. The
//! message is whole: it carries the OS or MCAP reason in words, so the error
//! reports no separate `source()` (a caller printing the chain would say
//! the reason twice).

use std::io;
use std::path::PathBuf;

/// Why a log could not be written, read, recovered, imported or exported.
#[derive(Debug)]
pub enum LogError {
    /// An operating-system call on a file failed.
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing ("create", "read", "rename to ...").
        action: String,
        /// The OS error.
        source: io::Error,
    },
    /// The MCAP writer refused or failed.
    Write {
        /// The file being written.
        path: PathBuf,
        /// The MCAP library's error.
        source: mcap::McapError,
    },
    /// The bytes are not (or no longer) a well-formed MCAP file.
    Corrupt {
        /// The file.
        path: PathBuf,
        /// Byte offset at or near the problem.
        offset: u64,
        /// What is wrong.
        reason: String,
    },
    /// One message could not be decoded; reading can go on past it.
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
    Metadata {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// A crashed recording's `.partial` file is in the way.
    PartialExists {
        /// The log that was to be created.
        path: PathBuf,
        /// The leftover partial file.
        partial: PathBuf,
    },
    /// A file-safety refusal or an I/O error from `lfd-fs` (an output that
    /// is an input, an input that is not a regular file, a full disk).
    File(lfd_fs::Error),
    /// A caller asked for something the log conventions do not allow.
    Usage {
        /// The file.
        path: PathBuf,
        /// What was refused and why.
        reason: String,
    },
}

impl std::fmt::Display for LogError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Io {
                path,
                action,
                source,
            } => write!(
                f,
                "{}: {action}: {}",
                path.display(),
                lfd_fs::describe_io(source)
            ),
            Self::Write { path, source } => {
                write!(
                    f,
                    "{}: writing MCAP: {}",
                    path.display(),
                    describe_mcap(source)
                )
            }
            Self::Corrupt {
                path,
                offset,
                reason,
            } => f.write_str(&corrupt_text(path, *offset, reason)),
            Self::BadMessage {
                path,
                channel,
                time_ns,
                reason,
            } => write!(
                f,
                "{}: message on {channel} at log time {time_ns} ns: {reason}",
                path.display()
            ),
            Self::Metadata { path, reason } => write!(f, "{}: metadata: {reason}", path.display()),
            Self::PartialExists { path, partial } => write!(
                f,
                "{}: {} already exists: an earlier recording did not finish; run `lfd log \
                 recover` on it or remove it",
                path.display(),
                partial.display()
            ),
            Self::File(e) => e.fmt(f),
            Self::Usage { path, reason } => write!(f, "{}: {reason}", path.display()),
        }
    }
}

impl std::error::Error for LogError {}

impl From<lfd_fs::Error> for LogError {
    fn from(e: lfd_fs::Error) -> Self {
        Self::File(e)
    }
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

/// Whether an I/O error from the MCAP writer is a full disk: the OS error
/// itself, one wrapped as an inner `io::Error`, or one the writer passed on
/// only as text (an `Other` error whose message ends in the OS error
/// number of ENOSPC or EDQUOT), as happens when the disk fills while a
/// chunk is written.
fn wrapped_disk_full(e: &io::Error) -> bool {
    if lfd_fs::is_disk_full(e) {
        return true;
    }
    if let Some(inner) = e.get_ref() {
        if let Some(io) = inner.downcast_ref::<io::Error>() {
            return lfd_fs::is_disk_full(io);
        }
        let text = inner.to_string();
        return [libc::ENOSPC, libc::EDQUOT]
            .iter()
            .any(|code| text.ends_with(&format!("(os error {code})")));
    }
    false
}

/// An MCAP library error in words; an I/O error (also one inside a
/// compression stream) without "(os error N)" and a full disk said plainly.
fn describe_mcap(e: &mcap::McapError) -> String {
    use std::error::Error as _;
    match e {
        mcap::McapError::Io(io) if wrapped_disk_full(io) => {
            lfd_fs::describe_io(&io::Error::from(io::ErrorKind::StorageFull))
        }
        mcap::McapError::Io(io) => {
            // The compressor wraps the OS error: describe the innermost.
            let inner = io
                .get_ref()
                .and_then(|i| i.downcast_ref::<io::Error>())
                .unwrap_or(io);
            lfd_fs::describe_io(inner)
        }
        other => match other.source().and_then(|s| s.downcast_ref::<io::Error>()) {
            Some(io) => lfd_fs::describe_io(io),
            None => other.to_string(),
        },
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
            } => wrapped_disk_full(source),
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
