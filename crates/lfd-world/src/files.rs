//! The library's only file output: simulated logs and the feedback
//! teacher's annotation files, written through `lfd-fs` (an exclusive
//! temporary beside the target, synced, renamed into place), so a crash
//! leaves the old file or the new one, never half of one.

use std::path::Path;

use crate::Error;
use crate::world::EpisodeLog;

/// Writes `bytes` to `path` atomically.
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    Ok(lfd_fs::write_atomically(path, bytes)?)
}

impl EpisodeLog {
    /// Writes the log to `path` (atomically). Its hash is [`EpisodeLog::sha256`].
    pub fn write_to(&self, path: &Path) -> Result<(), Error> {
        write_file_atomically(path, &self.bytes)
    }
}
