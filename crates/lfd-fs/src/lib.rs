//! Safe file output for every `lfd` command, written once.
//!
//! Every command that writes a file goes through this crate, so that the
//! project's file invariants hold everywhere the same way:
//! - an output is written under an exclusive temporary name in the output's
//!   own directory (`O_CREAT | O_EXCL | O_NOFOLLOW`, a name unique to the
//!   process and the call), synced, then renamed into place: a crash leaves
//!   the old file or the new one, never half of one, and a planted symlink
//!   is never followed ([`PendingFile`], [`write_atomically`]);
//! - a failed or abandoned write removes its own temporary (on drop), a
//!   process ended by SIGINT, SIGTERM or SIGHUP removes its live temporaries
//!   first when its `main` asked for it ([`remove_temporaries_on_termination`]),
//!   and a temporary left by a killed process (`kill -9`) is removed by the
//!   next write of the same output once that process is gone;
//! - an output that is the same file as one of the command's inputs, through
//!   a symlink, a hard link, `./` or `..`, is refused before anything is
//!   written ([`check_output`]);
//! - inputs that are not regular files (a FIFO, a terminal, a directory) are
//!   refused up front instead of hanging ([`open_regular`]), and text inputs
//!   are read up to a stated size ([`read_text_bounded`]);
//! - errors name the file the user asked for, never the hidden temporary,
//!   and say plainly when the disk is full.
//!
//! It depends on `std` and `libc` only: the robot's binaries link it too.
//! It never prints and reads no clock.

use std::fs::{File, OpenOptions};
use std::io::{self, Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Mutex, MutexGuard};

/// What went wrong, with the file the user named.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The output is one of the inputs (possibly through a link).
    #[error(
        "{output}: the output is the same file as the input {input}; choose another output (nothing was written)"
    )]
    SameFile {
        /// The output as given.
        output: PathBuf,
        /// The input it names.
        input: PathBuf,
    },
    /// An input is not a regular file.
    #[error("{path}: is {kind}, not a regular file; save it to a file first")]
    NotRegular {
        /// The input as given.
        path: PathBuf,
        /// What it is ("a FIFO (named pipe)", "a directory", ...).
        kind: &'static str,
    },
    /// A text input is larger than the stated limit.
    #[error("{path}: is larger than {limit_bytes} bytes, too large for this kind of file")]
    TooLarge {
        /// The input as given.
        path: PathBuf,
        /// The limit.
        limit_bytes: u64,
    },
    /// A file that must not be replaced appeared meanwhile.
    #[error("{path}: appeared on disk meanwhile; nothing was written over it")]
    Exists {
        /// The output as given.
        path: PathBuf,
    },
    /// An operating-system error on a file.
    #[error("{path}: cannot {op}: {}", describe_io(source))]
    Io {
        /// The file as the user named it (for an output: the output, not
        /// its temporary).
        path: PathBuf,
        /// What was being done ("open", "write", "rename into place", ...).
        op: &'static str,
        /// The OS error.
        source: io::Error,
    },
}

impl Error {
    /// An I/O error on `path` while doing `op`.
    pub fn io(path: &Path, op: &'static str, source: io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            op,
            source,
        }
    }

    /// Whether this error is a full disk (or an exceeded quota).
    pub fn is_disk_full(&self) -> bool {
        matches!(self, Self::Io { source, .. } if is_disk_full(source))
    }
}

/// Whether an OS error means that the disk (or the user's quota) is full.
pub fn is_disk_full(e: &io::Error) -> bool {
    matches!(e.raw_os_error(), Some(libc::ENOSPC) | Some(libc::EDQUOT))
        || e.kind() == io::ErrorKind::StorageFull
}

/// The reason of an OS error in words, without Rust's "(os error N)" suffix.
pub fn describe_io(e: &io::Error) -> String {
    if is_disk_full(e) {
        return "the disk is full (no space left on device)".to_owned();
    }
    let text = e.to_string();
    match text.find(" (os error ") {
        Some(i) => text[..i].to_owned(),
        None => text,
    }
}

/// Refuses an output that is the same file as any of `inputs`.
///
/// Files are compared by device and inode, so a symlink, a hard link, `./`
/// or `..` cannot hide an input. An output that does not exist yet cannot be
/// an input (inputs exist).
pub fn check_output(output: &Path, inputs: &[&Path]) -> Result<(), Error> {
    for input in inputs {
        if same_file(output, input) {
            return Err(Error::SameFile {
                output: output.to_path_buf(),
                input: input.to_path_buf(),
            });
        }
    }
    Ok(())
}

/// Whether two paths name the same existing file (links followed).
pub fn same_file(a: &Path, b: &Path) -> bool {
    match (std::fs::metadata(a), std::fs::metadata(b)) {
        (Ok(x), Ok(y)) => x.dev() == y.dev() && x.ino() == y.ino(),
        _ => false,
    }
}

/// What kind of non-regular file a mode names.
fn kind_of(meta: &std::fs::Metadata) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    let t = meta.file_type();
    if t.is_dir() {
        "a directory"
    } else if t.is_fifo() {
        "a FIFO (named pipe) or a pipe"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else {
        "not a regular file"
    }
}

/// Opens an input for reading, refusing anything but a regular file.
///
/// The file is opened non-blocking (so a FIFO with no writer cannot hang
/// the open), checked with `fstat`, and switched back to blocking reads.
pub fn open_regular(path: &Path) -> Result<File, Error> {
    let file = OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | libc::O_CLOEXEC)
        .open(path)
        .map_err(|e| Error::io(path, "open", e))?;
    let meta = file.metadata().map_err(|e| Error::io(path, "inspect", e))?;
    if !meta.is_file() {
        return Err(Error::NotRegular {
            path: path.to_path_buf(),
            kind: kind_of(&meta),
        });
    }
    use std::os::fd::AsRawFd;
    let fd = file.as_raw_fd();
    // SAFETY: `fd` is a live descriptor owned by `file`; F_GETFL/F_SETFL
    // only read and set its status flags.
    let rc = unsafe {
        let flags = libc::fcntl(fd, libc::F_GETFL);
        if flags < 0 {
            flags
        } else {
            libc::fcntl(fd, libc::F_SETFL, flags & !libc::O_NONBLOCK)
        }
    };
    if rc < 0 {
        return Err(Error::io(path, "open", io::Error::last_os_error()));
    }
    Ok(file)
}

/// Refuses a path that exists and is not a regular file (a FIFO, a
/// directory, a device) without opening it.
pub fn require_regular(path: &Path) -> Result<(), Error> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, "open", e))?;
    if meta.is_file() {
        Ok(())
    } else {
        Err(Error::NotRegular {
            path: path.to_path_buf(),
            kind: kind_of(&meta),
        })
    }
}

/// Reads a regular file of at most `limit_bytes` bytes.
pub fn read_bounded(path: &Path, limit_bytes: u64) -> Result<Vec<u8>, Error> {
    let file = open_regular(path)?;
    let mut out = Vec::new();
    let n = file
        .take(limit_bytes.saturating_add(1))
        .read_to_end(&mut out)
        .map_err(|e| Error::io(path, "read", e))?;
    if n as u64 > limit_bytes {
        return Err(Error::TooLarge {
            path: path.to_path_buf(),
            limit_bytes,
        });
    }
    Ok(out)
}

/// Reads a regular UTF-8 text file of at most `limit_bytes` bytes.
pub fn read_text_bounded(path: &Path, limit_bytes: u64) -> Result<String, Error> {
    let bytes = read_bounded(path, limit_bytes)?;
    String::from_utf8(bytes).map_err(|e| {
        Error::io(
            path,
            "read",
            io::Error::new(io::ErrorKind::InvalidData, format!("not UTF-8 text ({e})")),
        )
    })
}

/// The size limit for hand-written text inputs (annotations, operator sets,
/// pipelines, profiles, tracks): 16 MiB, far above any real file.
pub const TEXT_INPUT_LIMIT_BYTES: u64 = 16 << 20;

/// Creates the directory an output goes into, if it is missing.
pub fn create_parent_dir(target: &Path) -> Result<(), Error> {
    match target.parent() {
        Some(dir) if !dir.as_os_str().is_empty() => {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, "create directory", e))
        }
        _ => Ok(()),
    }
}

static NEXT_TEMP: AtomicU64 = AtomicU64::new(0);

/// The temporaries of this process that exist now (created, not yet
/// renamed or removed). Every creation, rename and removal of a temporary
/// happens with this lock held, and the termination thread holds it from
/// its cleanup to the end of the process, so no temporary can appear or be
/// left behind around a termination signal.
static LIVE_TEMPS: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn live_temps() -> MutexGuard<'static, Vec<PathBuf>> {
    LIVE_TEMPS
        .lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// The temporaries this process is writing now (for tests and messages).
pub fn live_temporaries() -> Vec<PathBuf> {
    live_temps().clone()
}

/// Makes SIGINT, SIGTERM and SIGHUP remove this process's live temporaries
/// before they end it (still by that signal, as the parent sees it).
///
/// Call it first in `main`, before any other thread starts: it blocks the
/// three signals in the calling thread (threads started later inherit
/// that) and waits for them in a thread of its own, so the cleanup runs as
/// ordinary code, not in a signal handler. A program whose library code
/// installs its own handlers for these signals should not call it. Without
/// it, a signal ends the process at once and its temporaries stay until
/// the next write of the same output removes them.
pub fn remove_temporaries_on_termination() {
    static STARTED: std::sync::Once = std::sync::Once::new();
    STARTED.call_once(|| {
        // SAFETY: sigset_t is plain data, initialised by sigemptyset before
        // use; pthread_sigmask only changes this thread's mask.
        let set = unsafe {
            let mut set: libc::sigset_t = std::mem::zeroed();
            libc::sigemptyset(&mut set);
            for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
                libc::sigaddset(&mut set, sig);
            }
            if libc::pthread_sigmask(libc::SIG_BLOCK, &set, std::ptr::null_mut()) != 0 {
                return;
            }
            set
        };
        let spawned = std::thread::Builder::new()
            .name("lfd-fs-termination".into())
            .spawn(move || wait_and_clean(set));
        if spawned.is_err() {
            // No thread to wait: let the signals act as before.
            // SAFETY: as above.
            unsafe { libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, std::ptr::null_mut()) };
        }
    });
}

/// Waits for one of `set`'s signals, removes the live temporaries and ends
/// the process by that signal.
fn wait_and_clean(set: libc::sigset_t) {
    let mut sig: libc::c_int = 0;
    // SAFETY: `set` is an initialised signal set and `sig` a valid out
    // pointer.
    while unsafe { libc::sigwait(&set, &mut sig) } != 0 {}
    let temps = live_temps();
    for temp in temps.iter() {
        let _ = std::fs::remove_file(temp);
    }
    // Keep the lock: no new temporary may appear until the process ends.
    // SAFETY: restoring the default action of a signal and unblocking it
    // in this thread, then raising it here, ends the process by it.
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
        let mut one: libc::sigset_t = std::mem::zeroed();
        libc::sigemptyset(&mut one);
        libc::sigaddset(&mut one, sig);
        libc::pthread_sigmask(libc::SIG_UNBLOCK, &one, std::ptr::null_mut());
        libc::raise(sig);
    }
    std::process::exit(128 + sig);
}

/// The directory of `target` ("." for a bare name).
fn dir_of(target: &Path) -> PathBuf {
    match target.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// The prefix every temporary of `target` starts with.
fn temp_prefix(target: &Path) -> String {
    let name = target
        .file_name()
        .map_or_else(|| "output".to_owned(), |n| n.to_string_lossy().into_owned());
    format!(".{name}.")
}

/// Whether a process with this id is running.
fn process_alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only checks for existence and permission.
    let rc = unsafe { libc::kill(pid, 0) };
    rc == 0 || io::Error::last_os_error().raw_os_error() != Some(libc::ESRCH)
}

/// Temporaries of `target` left behind by processes that are gone
/// (regular files named `.NAME.PID.N.tmp` whose process no longer runs).
pub fn stale_temporaries(target: &Path) -> Vec<PathBuf> {
    let prefix = temp_prefix(target);
    let Ok(entries) = std::fs::read_dir(dir_of(target)) else {
        return Vec::new();
    };
    let mut stale = Vec::new();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let Some(name) = name.to_str() else { continue };
        let Some(rest) = name.strip_prefix(&prefix) else {
            continue;
        };
        let Some(rest) = rest.strip_suffix(".tmp") else {
            continue;
        };
        let mut parts = rest.split('.');
        let (Some(pid), Some(n), None) = (parts.next(), parts.next(), parts.next()) else {
            continue;
        };
        let (Ok(pid), Ok(_)) = (pid.parse::<i32>(), n.parse::<u64>()) else {
            continue;
        };
        if pid <= 0 || pid as u32 == std::process::id() || process_alive(pid) {
            continue;
        }
        // Only a regular file of ours: never a link or anything planted.
        match entry.path().symlink_metadata() {
            Ok(m) if m.file_type().is_file() => stale.push(entry.path()),
            _ => {}
        }
    }
    stale.sort();
    stale
}

/// An output being written: an exclusive temporary beside the target that
/// becomes the target on [`PendingFile::commit`] and is removed if dropped
/// uncommitted.
#[derive(Debug)]
pub struct PendingFile {
    file: Option<File>,
    temp: PathBuf,
    target: PathBuf,
}

impl PendingFile {
    /// Creates an exclusive temporary in `target`'s directory (which must
    /// exist; see [`create_parent_dir`]). Temporaries of the same target left
    /// by processes that are gone are removed first.
    pub fn create(target: &Path) -> Result<Self, Error> {
        for old in stale_temporaries(target) {
            let _ = std::fs::remove_file(old);
        }
        let dir = dir_of(target);
        let prefix = temp_prefix(target);
        let pid = std::process::id();
        loop {
            let n = NEXT_TEMP.fetch_add(1, Ordering::Relaxed);
            let temp = dir.join(format!("{prefix}{pid}.{n}.tmp"));
            let mut live = live_temps();
            match OpenOptions::new()
                .write(true)
                .create_new(true)
                .mode(0o644)
                .custom_flags(libc::O_NOFOLLOW | libc::O_CLOEXEC)
                .open(&temp)
            {
                Ok(file) => {
                    live.push(temp.clone());
                    return Ok(Self {
                        file: Some(file),
                        temp,
                        target: target.to_path_buf(),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < u64::MAX => continue,
                Err(e) => return Err(Error::io(target, "create", e)),
            }
        }
    }

    /// The output this will become.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// The temporary's path (for messages about leftovers only).
    pub fn temp_path(&self) -> &Path {
        &self.temp
    }

    /// The open temporary.
    pub fn file_mut(&mut self) -> &mut File {
        self.file
            .as_mut()
            .unwrap_or_else(|| unreachable!("the file is taken only by commit"))
    }

    /// An I/O error of this output, named by its target.
    pub fn error(&self, op: &'static str, source: io::Error) -> Error {
        Error::io(&self.target, op, source)
    }

    fn finish(&mut self) -> Result<(), Error> {
        let file = self.file.take();
        if let Some(file) = file {
            file.sync_all().map_err(|e| self.error("write", e))?;
        }
        Ok(())
    }

    /// Syncs the temporary and renames it over the target.
    pub fn commit(mut self) -> Result<(), Error> {
        self.finish()?;
        {
            let mut live = live_temps();
            std::fs::rename(&self.temp, &self.target)
                .map_err(|e| Error::io(&self.target, "rename into place", e))?;
            live.retain(|p| *p != self.temp);
        }
        sync_dir(&self.target);
        self.temp = PathBuf::new();
        Ok(())
    }

    /// Syncs the temporary and links it in as the target only if no file
    /// of that name exists (a file that appeared meanwhile is never
    /// replaced: [`Error::Exists`]).
    pub fn commit_new(mut self) -> Result<(), Error> {
        self.finish()?;
        let mut live = live_temps();
        match std::fs::hard_link(&self.temp, &self.target) {
            Ok(()) => {
                let _ = std::fs::remove_file(&self.temp);
                live.retain(|p| *p != self.temp);
                drop(live);
                self.temp = PathBuf::new();
                sync_dir(&self.target);
                Ok(())
            }
            Err(e) if e.kind() == io::ErrorKind::AlreadyExists => {
                drop(live);
                Err(Error::Exists {
                    path: self.target.clone(),
                })
            }
            Err(e) => {
                drop(live);
                Err(Error::io(&self.target, "link into place", e))
            }
        }
    }
}

impl Write for PendingFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        self.file_mut().write(buf)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.file_mut().flush()
    }
}

impl Drop for PendingFile {
    fn drop(&mut self) {
        if !self.temp.as_os_str().is_empty() {
            self.file = None;
            let mut live = live_temps();
            let _ = std::fs::remove_file(&self.temp);
            live.retain(|p| *p != self.temp);
        }
    }
}

/// A directory output being written: an exclusive temporary directory
/// beside the target (`.NAME.PID.N.tmpdir`, created by `mkdir`, which never
/// follows a link) that becomes the target on [`PendingDir::commit_new`] and
/// is removed with everything in it if dropped uncommitted. Files inside are
/// written by the caller (the directory is new and private to this process).
#[derive(Debug)]
pub struct PendingDir {
    temp: PathBuf,
    target: PathBuf,
}

impl PendingDir {
    /// Creates the temporary directory in `target`'s parent (which must
    /// exist; see [`create_parent_dir`]).
    pub fn create(target: &Path) -> Result<Self, Error> {
        let dir = dir_of(target);
        let prefix = temp_prefix(target);
        let pid = std::process::id();
        loop {
            let n = NEXT_TEMP.fetch_add(1, Ordering::Relaxed);
            let temp = dir.join(format!("{prefix}{pid}.{n}.tmpdir"));
            match std::fs::create_dir(&temp) {
                Ok(()) => {
                    return Ok(Self {
                        temp,
                        target: target.to_path_buf(),
                    });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && n < u64::MAX => continue,
                Err(e) => return Err(Error::io(target, "create directory", e)),
            }
        }
    }

    /// The temporary directory to write into.
    pub fn path(&self) -> &Path {
        &self.temp
    }

    /// The directory this will become.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Renames the temporary directory to the target only if nothing of
    /// that name exists ([`Error::Exists`] otherwise; an empty directory
    /// is not replaced either).
    pub fn commit_new(mut self) -> Result<(), Error> {
        use std::os::unix::ffi::OsStrExt;
        let c = |p: &Path| std::ffi::CString::new(p.as_os_str().as_bytes());
        let (Ok(from), Ok(to)) = (c(&self.temp), c(&self.target)) else {
            return Err(Error::io(
                &self.target,
                "rename into place",
                io::Error::from(io::ErrorKind::InvalidInput),
            ));
        };
        // SAFETY: both are valid NUL-terminated paths; renameat2 only reads them.
        let rc = unsafe {
            libc::renameat2(
                libc::AT_FDCWD,
                from.as_ptr(),
                libc::AT_FDCWD,
                to.as_ptr(),
                libc::RENAME_NOREPLACE,
            )
        };
        if rc != 0 {
            let e = io::Error::last_os_error();
            return Err(if e.kind() == io::ErrorKind::AlreadyExists {
                Error::Exists {
                    path: self.target.clone(),
                }
            } else {
                Error::io(&self.target, "rename into place", e)
            });
        }
        self.temp = PathBuf::new();
        sync_dir(&self.target);
        Ok(())
    }
}

impl Drop for PendingDir {
    fn drop(&mut self) {
        if !self.temp.as_os_str().is_empty() {
            let _ = std::fs::remove_dir_all(&self.temp);
        }
    }
}

/// Makes a rename in `target`'s directory durable; a failure here loses
/// nothing written, so it is not an error.
fn sync_dir(target: &Path) {
    if let Ok(d) = File::open(dir_of(target)) {
        let _ = d.sync_all();
    }
}

/// Writes `bytes` to `target` atomically (exclusive temporary, sync, rename).
pub fn write_atomically(target: &Path, bytes: &[u8]) -> Result<(), Error> {
    let mut out = PendingFile::create(target)?;
    out.write_all(bytes).map_err(|e| out.error("write", e))?;
    out.commit()
}

/// Writes `bytes` to `target` only if no file of that name exists.
pub fn write_new(target: &Path, bytes: &[u8]) -> Result<(), Error> {
    let mut out = PendingFile::create(target)?;
    out.write_all(bytes).map_err(|e| out.error("write", e))?;
    out.commit_new()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("lfd-fs-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch dir");
        dir
    }

    fn leftovers(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .expect("read dir")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .filter(|n| n.ends_with(".tmp"))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn atomic_write_replaces_and_leaves_no_temporary() {
        let dir = scratch("replace");
        let p = dir.join("out.txt");
        write_atomically(&p, b"one").expect("write");
        write_atomically(&p, b"two").expect("rewrite");
        assert_eq!(std::fs::read(&p).expect("read"), b"two");
        assert!(leftovers(&dir).is_empty());
        let e = write_atomically(&dir.join("no/such/dir/x"), b"").expect_err("missing dir");
        assert!(e.to_string().contains("no/such/dir/x"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn a_dropped_write_removes_its_temporary() {
        let dir = scratch("drop");
        let p = dir.join("out.bin");
        {
            let mut w = PendingFile::create(&p).expect("create");
            w.write_all(b"half").expect("write");
            assert!(w.temp_path().exists());
        }
        assert!(!p.exists());
        assert!(leftovers(&dir).is_empty());
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn a_planted_symlink_is_never_followed() {
        let dir = scratch("symlink");
        let victim = dir.join("victim.txt");
        std::fs::write(&victim, b"precious").expect("victim");
        let p = dir.join("out.txt");
        // Plant links under every temporary name the next writes could take.
        let pid = std::process::id();
        let start = NEXT_TEMP.load(Ordering::Relaxed);
        for n in start..start + 64 {
            let _ =
                std::os::unix::fs::symlink(&victim, dir.join(format!(".out.txt.{pid}.{n}.tmp")));
        }
        write_atomically(&p, b"new").expect("write past the links");
        assert_eq!(std::fs::read(&victim).expect("victim"), b"precious");
        assert_eq!(std::fs::read(&p).expect("out"), b"new");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn live_temporaries_are_registered_until_renamed_or_removed() {
        let dir = scratch("live");
        let p = dir.join("out.bin");
        let a = PendingFile::create(&p).expect("create");
        let b = PendingFile::create(&p).expect("create");
        let (ta, tb) = (a.temp_path().to_path_buf(), b.temp_path().to_path_buf());
        let live = live_temporaries();
        assert!(live.contains(&ta) && live.contains(&tb), "{live:?}");
        a.commit().expect("commit");
        drop(b);
        let live = live_temporaries();
        assert!(!live.contains(&ta) && !live.contains(&tb), "{live:?}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn commit_new_never_replaces() {
        let dir = scratch("new");
        let p = dir.join("a.toml");
        write_new(&p, b"first").expect("first");
        let e = write_new(&p, b"second").expect_err("exists");
        assert!(matches!(e, Error::Exists { .. }), "{e}");
        assert_eq!(std::fs::read(&p).expect("read"), b"first");
        assert!(leftovers(&dir).is_empty());
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn stale_temporaries_of_dead_processes_are_cleaned_live_ones_kept() {
        let dir = scratch("stale");
        let p = dir.join("data.parquet");
        // pid 2^22+7 is above Linux's pid_max default: never running.
        let dead = dir.join(".data.parquet.4194311.0.tmp");
        std::fs::write(&dead, b"x").expect("dead temp");
        let live = dir.join(format!(".data.parquet.{}.999999.tmp", std::process::id()));
        std::fs::write(&live, b"x").expect("own temp");
        let other = dir.join(".other.4194311.0.tmp");
        std::fs::write(&other, b"x").expect("other target");
        assert_eq!(stale_temporaries(&p), vec![dead.clone()]);
        write_atomically(&p, b"y").expect("write");
        assert!(!dead.exists());
        assert!(live.exists() && other.exists());
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn outputs_naming_inputs_are_refused_through_links_and_dots() {
        let dir = scratch("same");
        let input = dir.join("in.mcap");
        std::fs::write(&input, b"log").expect("input");
        std::os::unix::fs::symlink(&input, dir.join("sym.mcap")).expect("symlink");
        std::fs::hard_link(&input, dir.join("hard.mcap")).expect("hard link");
        std::fs::create_dir_all(dir.join("sub")).expect("sub");
        for out in [
            input.clone(),
            dir.join("sym.mcap"),
            dir.join("hard.mcap"),
            dir.join("./in.mcap"),
            dir.join("sub/../in.mcap"),
        ] {
            let e = check_output(&out, &[Path::new("/nonexistent"), &input]).expect_err("same");
            assert!(e.to_string().contains("same file"), "{e}");
        }
        check_output(&dir.join("new.mcap"), &[&input]).expect("a new file is fine");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn non_regular_inputs_are_refused_without_hanging() {
        let dir = scratch("fifo");
        let fifo = dir.join("pipe");
        let c = std::ffi::CString::new(fifo.to_string_lossy().as_bytes()).expect("cstring");
        // SAFETY: a valid NUL-terminated path.
        assert_eq!(unsafe { libc::mkfifo(c.as_ptr(), 0o600) }, 0);
        let e = open_regular(&fifo).expect_err("fifo");
        assert!(e.to_string().contains("FIFO"), "{e}");
        let e = open_regular(&dir).expect_err("dir");
        assert!(e.to_string().contains("directory"), "{e}");
        assert!(require_regular(&fifo).is_err());
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn bounded_reads_refuse_what_is_too_large() {
        let dir = scratch("bounded");
        let p = dir.join("a.toml");
        std::fs::write(&p, "x = 1\n").expect("write");
        assert_eq!(read_text_bounded(&p, 6).expect("fits"), "x = 1\n");
        let e = read_text_bounded(&p, 5).expect_err("too large");
        assert!(matches!(e, Error::TooLarge { limit_bytes: 5, .. }), "{e}");
        let e = read_text_bounded(Path::new("/dev/zero"), 5).expect_err("device");
        assert!(e.to_string().contains("character device"), "{e}");
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }

    #[test]
    fn messages_say_disk_full_and_drop_os_error_numbers() {
        let full = io::Error::from_raw_os_error(libc::ENOSPC);
        let e = Error::io(Path::new("out.parquet"), "write", full);
        assert!(e.is_disk_full());
        assert_eq!(
            e.to_string(),
            "out.parquet: cannot write: the disk is full (no space left on device)"
        );
        let missing = io::Error::from_raw_os_error(libc::ENOENT);
        let e = Error::io(Path::new("/nonexistent.mcap"), "open", missing);
        assert_eq!(
            e.to_string(),
            "/nonexistent.mcap: cannot open: No such file or directory"
        );
    }

    #[test]
    fn a_pending_dir_becomes_the_target_once_and_never_replaces_one() {
        let base = scratch("pending-dir");
        let _ = std::fs::remove_dir_all(&base);
        std::fs::create_dir_all(&base).expect("scratch io");
        let target = base.join("out");
        let d = PendingDir::create(&target).expect("scratch io");
        std::fs::write(d.path().join("a.txt"), b"a").expect("scratch io");
        let temp = d.path().to_path_buf();
        d.commit_new().expect("scratch io");
        assert_eq!(
            std::fs::read(target.join("a.txt")).expect("scratch io"),
            b"a"
        );
        assert!(!temp.exists());
        // An existing (even empty) directory is never replaced; the
        // temporary is removed on drop.
        let empty = base.join("empty");
        std::fs::create_dir(&empty).expect("scratch io");
        let d = PendingDir::create(&empty).expect("scratch io");
        std::fs::write(d.path().join("b.txt"), b"b").expect("scratch io");
        let temp = d.path().to_path_buf();
        assert!(matches!(d.commit_new(), Err(Error::Exists { .. })));
        assert!(!temp.exists(), "the temporary directory is removed");
        assert!(
            std::fs::read_dir(&empty)
                .expect("scratch io")
                .next()
                .is_none()
        );
        let _ = std::fs::remove_dir_all(&base);
    }
}
