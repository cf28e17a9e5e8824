//! The library's only file output: simulated logs and the feedback
//! teacher's annotation files, each written to a temporary name in the
//! target's directory, synced, then renamed into place, so a crash leaves
//! the old file or the new one, never half of one.

use std::fs::File;
use std::io::Write;
use std::path::{Path, PathBuf};

use crate::Error;
use crate::world::EpisodeLog;

/// The OS error type of [`Error::Io`].
pub(crate) type IoError = std::io::Error;

/// Writes `bytes` to `path` atomically (temporary sibling, fsync, rename).
pub fn write_file_atomically(path: &Path, bytes: &[u8]) -> Result<(), Error> {
    let io = |op: &'static str, p: &Path| {
        let p = p.to_path_buf();
        move |source| Error::Io {
            path: p,
            op,
            source,
        }
    };
    let mut name = path
        .file_name()
        .map(|n| n.to_os_string())
        .unwrap_or_default();
    name.push(format!(".tmp-{}", std::process::id()));
    let tmp: PathBuf = path.with_file_name(name);
    let result = (|| {
        let mut f = File::create(&tmp).map_err(io("create", &tmp))?;
        f.write_all(bytes).map_err(io("write", &tmp))?;
        f.sync_all().map_err(io("sync", &tmp))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(io("rename into place", path))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    // Make the rename durable; failing here loses nothing written.
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty())
        && let Ok(d) = File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

impl EpisodeLog {
    /// Writes the log to `path` (atomically). Its hash is [`EpisodeLog::sha256`].
    pub fn write_to(&self, path: &Path) -> Result<(), Error> {
        write_file_atomically(path, &self.bytes)
    }
}
