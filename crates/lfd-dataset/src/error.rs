//! The one error type of the crate. Every variant names the file (and where
//! it helps, the episode) it is about, so a printed message is enough to act
//! on.

use std::path::PathBuf;

/// Why a conversion, a dataset write or a dataset read failed.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An operating-system call on a file failed.
    #[error("{}: {action}: {}", .path.display(), lfd_fs::describe_io(.source))]
    Io {
        /// The file.
        path: PathBuf,
        /// What we were doing ("open", "read", "rename into place").
        action: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The log could not be read (corrupt, truncated, bad metadata). Without
    /// `--allow-truncated` any such error stops the conversion. The log
    /// reader's message already names the file, so it is shown as it is.
    #[error("{source}")]
    Log {
        /// The log.
        path: PathBuf,
        /// The log reader's error (it names the byte offset where it can).
        source: lfd_log::LogError,
    },
    /// A file could not be read or written safely: the output is one of
    /// the inputs, an input is not a regular file, a write failed (the
    /// message names the output, never its temporary, and says when the
    /// disk is full; the temporary is removed).
    #[error(transparent)]
    File(#[from] lfd_fs::Error),
    /// The conversion produced no step: the dataset would be empty, so none
    /// is written.
    #[error(
        "{}: no step to write, nothing was written: {reason}",
        .output.display()
    )]
    NoSteps {
        /// The dataset that was asked for.
        output: PathBuf,
        /// What was missing (no `/episode` events, or episodes without
        /// status), and how to add it.
        reason: String,
    },
    /// The log has no `lfd` metadata record, so its robot profile is unknown.
    #[error(
        "{}: no `lfd` metadata record before the first CAN frame: the robot profile is unknown",
        .path.display()
    )]
    NoProfile {
        /// The log.
        path: PathBuf,
    },
    /// The log's `lfd.run` metadata holds a `policy` that is not JSON or a
    /// `selection_seed` that is not a decimal u64.
    #[error("{}: `lfd.run` metadata `{key}`: {reason}", .path.display())]
    RunMetadata {
        /// The log.
        path: PathBuf,
        /// The key (`policy`, `selection_seed`).
        key: &'static str,
        /// What is wrong with its value.
        reason: String,
    },
    /// A log's `sim.trajectory` metadata is not a path.
    #[error("{}: `lfd` metadata `sim.trajectory`: {reason}", .path.display())]
    TrajectoryMetadata {
        /// The log.
        path: PathBuf,
        /// What is wrong with its value.
        reason: String,
    },
    /// A log's `track` metadata is not a track file (`lfd_track::Track::parse`
    /// refuses it).
    #[error("{}: `lfd` metadata `track`: {reason}", .path.display())]
    TrackMetadata {
        /// The log.
        path: PathBuf,
        /// Why the track does not parse (the line or point and the reason).
        reason: String,
    },
    /// The same log was given twice.
    #[error(
        "{} and {} are the same log (SHA-256 {sha256}): give each log once",
        .first.display(), .second.display()
    )]
    DuplicateInput {
        /// Where it was first given.
        first: PathBuf,
        /// Where it was given again.
        second: PathBuf,
        /// Their common digest.
        sha256: String,
    },
    /// Logs of different robot profiles in one conversion.
    #[error(
        "{} was recorded with robot profile `{found}` but {} with `{expected}`: \
         convert them separately, or pass `--reconcile profiles` to decode each log \
         with its own profile (the manifest then lists each)",
        .path.display(), .first_path.display()
    )]
    MixedProfiles {
        /// The log whose profile differs.
        path: PathBuf,
        /// Its profile name.
        found: String,
        /// The first log.
        first_path: PathBuf,
        /// The first log's profile name.
        expected: String,
    },
    /// An episode of another task than the one converted for.
    #[error(
        "{}: episode {episode_id} is of task `{found}`, not `{expected}`: convert it \
         separately, or pass `--reconcile skip-other-tasks` (leave it out, reported) \
         or `--reconcile relabel-tasks` (compute `{expected}`'s observation for it)",
        .path.display()
    )]
    OtherTask {
        /// The log.
        path: PathBuf,
        /// The episode.
        episode_id: u32,
        /// The episode's task.
        found: String,
        /// The task asked for.
        expected: String,
    },
    /// The task asked for is unknown, or its observation failed on a step.
    #[error("{}: episode {episode_id}: {source}", .path.display())]
    Observation {
        /// The log.
        path: PathBuf,
        /// The episode.
        episode_id: u32,
        /// The task's error (missing goal, non-finite state).
        source: lfd_task::Error,
    },
    /// The task name is unknown to this build.
    #[error("{0}")]
    Task(lfd_task::Error),
    /// The task's action space is not the (v, omega) the logs record.
    #[error(
        "task `{task}` has action dimensions [{found}]; the converter records (v, omega) \
         commands and can only fill a 2-D (v, omega) action"
    )]
    ActionSpace {
        /// The task.
        task: String,
        /// Its action dimension names, comma separated.
        found: String,
    },
    /// A conversion option is out of range.
    #[error("invalid option {option} = {value}: {reason}")]
    Option {
        /// The option.
        option: &'static str,
        /// Its value as given.
        value: String,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A log time does not fit the dataset's signed 64-bit nanoseconds.
    #[error("{}: log time {time_ns} ns is past the year 2262", .path.display())]
    TimeRange {
        /// The log.
        path: PathBuf,
        /// The offending time.
        time_ns: u64,
    },
    /// Nothing to convert.
    #[error("no log given")]
    NoInput,
    /// The Parquet or Arrow library refused (writing or reading a dataset).
    #[error("{}: Parquet: {message}", .path.display())]
    Parquet {
        /// The dataset.
        path: PathBuf,
        /// The library's message.
        message: String,
    },
    /// A dataset file lacks our manifest or has another schema version.
    #[error("{}: not an lfd steps dataset: {reason}", .path.display())]
    NotADataset {
        /// The file.
        path: PathBuf,
        /// What is missing or different.
        reason: String,
    },
    /// An output (a fleet directory, a LeRobot export) or its inputs cannot
    /// be what was asked: the reason says why and what to do.
    #[error("{}: {reason}", .path.display())]
    Refused {
        /// The file or directory.
        path: PathBuf,
        /// Why.
        reason: String,
    },
}

impl Error {
    pub(crate) fn refused(path: impl Into<PathBuf>, reason: impl Into<String>) -> Self {
        Self::Refused {
            path: path.into(),
            reason: reason.into(),
        }
    }

    pub(crate) fn io(
        path: impl Into<PathBuf>,
        action: impl Into<String>,
        source: std::io::Error,
    ) -> Self {
        Self::Io {
            path: path.into(),
            action: action.into(),
            source,
        }
    }

    pub(crate) fn parquet(path: impl Into<PathBuf>, e: impl std::fmt::Display) -> Self {
        Self::Parquet {
            path: path.into(),
            message: e.to_string(),
        }
    }
}
