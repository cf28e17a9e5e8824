//! The keyboard of `lfd-teleop --keyboard`: a terminal in non-canonical,
//! no-echo mode (termios through libc) and a pure decoder from the bytes a
//! terminal sends to teleoperation inputs.
//!
//! Keys: the arrow keys (or w/s/a/d) raise and lower the speeds, space
//! stops, `q`, `Q` or Ctrl-D quits. Beside a running `lfd-run`
//! (`lfd-teleop --standby` or `--deadman`): `t` takes over and hands back,
//! `e` ends the run's episode, and holding `g` is the dead-man's enable key
//! (a terminal reports presses, not releases: see
//! [`crate::teleop::EnableKey`]). Signals stay enabled (ISIG is kept), so
//! Ctrl-C arrives as SIGINT and is handled by the stop flag like anywhere
//! else (a 0x03 byte, should one arrive, also quits).

use std::io;
use std::os::fd::RawFd;

use lfd_rmp::{TeleopInput, TeleopKey};

use crate::Error;
use crate::teleop::TeacherInput;

/// One decoded key: a teleoperation input or a teacher's key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Key {
    /// Speeds, stop, quit.
    Teleop(TeleopInput),
    /// Takeover, end of episode, dead-man enable.
    Teacher(TeacherInput),
}

/// Decodes terminal bytes into inputs, keeping an escape sequence split
/// across two reads.
#[derive(Debug, Clone, Default)]
pub struct KeyDecoder {
    pending: [u8; 2],
    pending_len: usize,
}

impl KeyDecoder {
    /// A decoder with nothing pending.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds bytes; appends the teleoperation inputs they complete to
    /// `out`. Unknown bytes and sequences, and the teacher's keys, are
    /// ignored.
    pub fn feed(&mut self, bytes: &[u8], out: &mut Vec<TeleopInput>) {
        let mut keys = Vec::new();
        self.feed_keys(bytes, &mut keys);
        out.extend(keys.into_iter().filter_map(|k| match k {
            Key::Teleop(i) => Some(i),
            Key::Teacher(_) => None,
        }));
    }

    /// Feeds bytes; appends every key they complete to `out`, the teacher's
    /// keys included. Unknown bytes and sequences are ignored.
    pub fn feed_keys(&mut self, bytes: &[u8], out: &mut Vec<Key>) {
        for &b in bytes {
            match (self.pending_len, b) {
                (0, 0x1B) => {
                    self.pending[0] = b;
                    self.pending_len = 1;
                }
                (0, _) => out.extend(plain_key(b)),
                // CSI (ESC [) and SS3 (ESC O, application cursor mode).
                (1, b'[' | b'O') => {
                    self.pending[1] = b;
                    self.pending_len = 2;
                }
                (1, 0x1B) => {} // a lone Esc followed by another: keep waiting
                (1, _) => {
                    self.pending_len = 0;
                    out.extend(plain_key(b));
                }
                (_, _) => {
                    self.pending_len = 0;
                    let key = match b {
                        b'A' => Some(TeleopKey::Up),
                        b'B' => Some(TeleopKey::Down),
                        b'C' => Some(TeleopKey::Right),
                        b'D' => Some(TeleopKey::Left),
                        _ => None,
                    };
                    out.extend(key.map(|k| Key::Teleop(TeleopInput::Key(k))));
                }
            }
        }
    }
}

fn plain_key(b: u8) -> Option<Key> {
    let teacher = match b {
        b't' | b'T' => Some(TeacherInput::Toggle),
        b'e' | b'E' => Some(TeacherInput::EndEpisode),
        b'g' | b'G' => Some(TeacherInput::EnablePress),
        _ => None,
    };
    if let Some(t) = teacher {
        return Some(Key::Teacher(t));
    }
    Some(Key::Teleop(match b {
        b' ' => TeleopInput::Key(TeleopKey::Space),
        b'w' | b'W' => TeleopInput::Key(TeleopKey::Up),
        b's' | b'S' => TeleopInput::Key(TeleopKey::Down),
        b'a' | b'A' => TeleopInput::Key(TeleopKey::Left),
        b'd' | b'D' => TeleopInput::Key(TeleopKey::Right),
        b'q' | b'Q' | 0x03 | 0x04 => TeleopInput::End,
        _ => return None,
    }))
}

/// A terminal switched to non-canonical, no-echo input; restored on drop
/// (also when the program leaves through an error).
#[derive(Debug)]
pub struct RawTerminal {
    fd: RawFd,
    saved: libc::termios,
}

impl RawTerminal {
    /// Switches standard input. Fails when it is not a terminal.
    pub fn stdin() -> Result<Self, Error> {
        Self::new(libc::STDIN_FILENO)
    }

    /// Switches the terminal open on `fd` (which must stay open while this
    /// lives). Fails when it is not a terminal.
    pub fn new(fd: RawFd) -> Result<Self, Error> {
        // SAFETY: all-zero is a valid termios; tcgetattr fills it.
        let mut saved: libc::termios = unsafe { std::mem::zeroed() };
        // SAFETY: valid fd number and pointer.
        if unsafe { libc::tcgetattr(fd, &mut saved) } != 0 {
            return Err(Error::Terminal {
                what: "--keyboard needs a terminal on standard input (tcgetattr)",
                source: io::Error::last_os_error(),
            });
        }
        let mut raw = saved;
        raw.c_lflag &= !(libc::ICANON | libc::ECHO);
        raw.c_cc[libc::VMIN] = 0;
        raw.c_cc[libc::VTIME] = 0;
        // SAFETY: valid fd and termios.
        if unsafe { libc::tcsetattr(fd, libc::TCSANOW, &raw) } != 0 {
            return Err(Error::Terminal {
                what: "cannot switch the terminal to key-by-key input (tcsetattr)",
                source: io::Error::last_os_error(),
            });
        }
        Ok(Self { fd, saved })
    }

    /// Reads what is available without waiting into `buf`; returns the
    /// number of bytes (0 when nothing was typed).
    pub fn read_available(&self, buf: &mut [u8]) -> Result<usize, Error> {
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd, zero timeout.
        let rc = unsafe { libc::poll(&mut pfd, 1, 0) };
        if rc <= 0 {
            return Ok(0);
        }
        // SAFETY: `buf` is valid for `buf.len()` bytes.
        let n = unsafe { libc::read(self.fd, buf.as_mut_ptr().cast(), buf.len()) };
        if n < 0 {
            let e = io::Error::last_os_error();
            return match e.raw_os_error() {
                Some(libc::EINTR) | Some(libc::EAGAIN) => Ok(0),
                _ => Err(Error::Terminal {
                    what: "reading the keyboard",
                    source: e,
                }),
            };
        }
        Ok(n as usize)
    }
}

impl Drop for RawTerminal {
    fn drop(&mut self) {
        // SAFETY: restoring the attributes read at construction.
        unsafe { libc::tcsetattr(self.fd, libc::TCSANOW, &self.saved) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use TeleopKey::{Down, Left, Right, Space, Up};

    fn check(chunks: &[&[u8]], expected: &[TeleopInput]) {
        let mut d = KeyDecoder::new();
        let mut out = Vec::new();
        for c in chunks {
            d.feed(c, &mut out);
        }
        assert_eq!(out, expected, "{chunks:?}");
    }

    /// Opens a pseudo-terminal pair: (controller, terminal).
    fn pty() -> (std::fs::File, std::fs::File) {
        use std::os::fd::FromRawFd;
        // SAFETY: plain libc calls on descriptors we own; ptsname's buffer
        // is copied before any other call.
        unsafe {
            let m = libc::posix_openpt(libc::O_RDWR | libc::O_NOCTTY);
            assert!(m >= 0, "posix_openpt: {}", io::Error::last_os_error());
            assert_eq!(libc::grantpt(m), 0);
            assert_eq!(libc::unlockpt(m), 0);
            let name = std::ffi::CStr::from_ptr(libc::ptsname(m)).to_owned();
            let s = libc::open(name.as_ptr(), libc::O_RDWR | libc::O_NOCTTY);
            assert!(s >= 0, "open pty: {}", io::Error::last_os_error());
            (std::fs::File::from_raw_fd(m), std::fs::File::from_raw_fd(s))
        }
    }

    fn lflag(fd: RawFd) -> libc::tcflag_t {
        // SAFETY: valid fd and termios.
        unsafe {
            let mut t: libc::termios = std::mem::zeroed();
            assert_eq!(libc::tcgetattr(fd, &mut t), 0);
            t.c_lflag
        }
    }

    #[test]
    fn raw_terminal_reads_keys_without_enter_and_restores() {
        use std::io::Write;
        use std::os::fd::AsRawFd;
        let (mut controller, terminal) = pty();
        let fd = terminal.as_raw_fd();
        let before = lflag(fd);
        assert_ne!(before & libc::ICANON, 0, "a fresh pty is canonical");
        {
            let raw = RawTerminal::new(fd).expect("raw mode");
            assert_eq!(lflag(fd) & (libc::ICANON | libc::ECHO), 0);
            assert_ne!(lflag(fd) & libc::ISIG, 0, "signals stay on");
            let mut buf = [0u8; 16];
            assert_eq!(raw.read_available(&mut buf).expect("read"), 0);
            controller.write_all(b"\x1b[A ").expect("type");
            let mut got = Vec::new();
            for _ in 0..100 {
                let n = raw.read_available(&mut buf).expect("read");
                got.extend_from_slice(&buf[..n]);
                if got.len() >= 4 {
                    break;
                }
                std::thread::sleep(std::time::Duration::from_millis(5));
            }
            let mut out = Vec::new();
            KeyDecoder::new().feed(&got, &mut out);
            assert_eq!(out, [TeleopInput::Key(Up), TeleopInput::Key(Space)]);
        }
        assert_eq!(lflag(fd), before, "restored on drop");
        let (r, _w) = {
            let mut fds = [0; 2];
            // SAFETY: valid array of two ints.
            assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0);
            use std::os::fd::FromRawFd;
            // SAFETY: fresh descriptors we own.
            unsafe {
                (
                    std::fs::File::from_raw_fd(fds[0]),
                    std::fs::File::from_raw_fd(fds[1]),
                )
            }
        };
        let e = RawTerminal::new(r.as_raw_fd()).expect_err("a pipe is no terminal");
        assert!(e.to_string().contains("terminal"), "{e}");
    }

    #[test]
    fn decodes_arrows_space_and_quit() {
        use TeleopInput::{End, Key};
        check(
            &[b"\x1b[A\x1b[B\x1b[C\x1b[D"],
            &[Key(Up), Key(Down), Key(Right), Key(Left)],
        );
        check(&[b"\x1bOA"], &[Key(Up)]);
        check(&[b" q"], &[Key(Space), End]);
        check(&[b"\x03"], &[End]);
        check(&[b"wasd"], &[Key(Up), Key(Left), Key(Down), Key(Right)]);
        // Split across reads.
        check(&[b"\x1b", b"[", b"A"], &[Key(Up)]);
        check(&[b"\x1b[", b"D "], &[Key(Left), Key(Space)]);
        // Unknown sequences and bytes are ignored; a lone Esc then a key.
        check(&[b"\x1b[Zx\x1b\x1b[A"], &[Key(Up)]);
        check(&[b"\x1b "], &[Key(Space)]);
        // The teacher's keys are not teleoperation inputs.
        check(&[b"tge"], &[]);
    }

    #[test]
    fn decodes_the_teachers_keys() {
        let mut d = KeyDecoder::new();
        let mut out = Vec::new();
        d.feed_keys(b"t\x1b[Agge q", &mut out);
        assert_eq!(
            out,
            [
                super::Key::Teacher(TeacherInput::Toggle),
                super::Key::Teleop(TeleopInput::Key(Up)),
                super::Key::Teacher(TeacherInput::EnablePress),
                super::Key::Teacher(TeacherInput::EnablePress),
                super::Key::Teacher(TeacherInput::EndEpisode),
                super::Key::Teleop(TeleopInput::Key(Space)),
                super::Key::Teleop(TeleopInput::End),
            ]
        );
    }
}
