//! SocketCAN for the on-robot binaries and the simulated RMP: a raw CAN
//! socket with kernel receive timestamps and kernel drop counts, plus the two
//! small OS helpers those loops need (an absolute-time sleep and a SIGINT /
//! SIGTERM flag).
//!
//! In: an interface name; out: [`RxFrame`]s (frame, kernel receive time in ns
//! since the Unix epoch, cumulative `SO_RXQ_OVFL` drop counter) and sent
//! frames. Called by `lfd-record`, `lfd-run`, `lfd-teleop` and
//! `lfd-rmp-sim`. It talks to the kernel through `libc` directly because it
//! needs `recvmsg` control messages (timestamps, overflow counts) that the
//! socket crates do not expose without allocation.
//!
//! It never allocates per frame: receive buffers live in the socket. It never
//! panics on what the bus delivers: extended, RTR and CAN FD frames are
//! counted ([`CanSocket::foreign_frames`]) and skipped, since the RMP speaks
//! only classic 11-bit data frames. CAN error frames are data: the socket
//! subscribes to every class (`CAN_RAW_ERR_FILTER` = `CAN_ERR_MASK`) and keeps
//! the ones it reads in a fixed ring of [`ERROR_RING_LEN`] (no allocation;
//! the oldest is overwritten and counted when nobody takes them), taken with
//! [`CanSocket::take_error_frame`] as [`lfd_rmp::ErrorFrame`]s.

use std::io;
use std::mem::{MaybeUninit, size_of, zeroed};
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd, RawFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use lfd_rmp::{CanFrame, ErrorFrame};

mod bus;
pub use bus::{RealtimeClock, SocketBus};

/// What went wrong with a CAN interface; every variant names it.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    /// The kernel has no SocketCAN (`socket(AF_CAN)` fails).
    #[error(
        "cannot open CAN interface `{iface}`: this kernel has no SocketCAN support ({os_error}); \
         on a machine without CAN run the vcan suite in its VM (tests/vcan/run.sh)"
    )]
    NoSocketCan {
        /// Interface.
        iface: String,
        /// The OS error.
        os_error: io::Error,
    },
    /// No interface of that name.
    #[error("CAN interface `{iface}` does not exist (see `ip link show`)")]
    NoSuchInterface {
        /// Interface.
        iface: String,
    },
    /// Any other failure of a socket call.
    #[error("CAN interface `{iface}`: {op} failed: {os_error}")]
    Io {
        /// Interface.
        iface: String,
        /// The call that failed.
        op: &'static str,
        /// The OS error.
        os_error: io::Error,
    },
}

/// One received frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RxFrame {
    /// The frame.
    pub frame: CanFrame,
    /// Kernel receive timestamp (ns since the Unix epoch, `CLOCK_REALTIME`);
    /// the user-space clock when the kernel gave none.
    pub time_ns: u64,
    /// The kernel's cumulative count of frames dropped for this socket because
    /// its receive queue overflowed (`SO_RXQ_OVFL`), as of this frame.
    pub drops_total: u32,
}

/// A raw CAN socket bound to one interface.
#[derive(Debug)]
pub struct CanSocket {
    fd: OwnedFd,
    iface: String,
    drops_total: u32,
    foreign_frames: u64,
    errors: [ErrorFrame; ERROR_RING_LEN],
    errors_head: usize,
    errors_len: usize,
    errors_overwritten: u64,
}

/// Error frames kept between two takes; older ones are overwritten.
pub const ERROR_RING_LEN: usize = 64;

const NO_ERROR: ErrorFrame = ErrorFrame {
    iface: 0,
    time_ns: 0,
    class_bits: 0,
    data: [0; 8],
};

/// `CAN_ERR_MASK`: every error class.
const CAN_ERR_MASK: u32 = 0x1FFF_FFFF;
/// `CAN_RAW_ERR_FILTER` (linux/can/raw.h).
const CAN_RAW_ERR_FILTER: i32 = 2;

const CAN_EFF_FLAG: u32 = 0x8000_0000;
const CAN_RTR_FLAG: u32 = 0x4000_0000;
const CAN_ERR_FLAG: u32 = 0x2000_0000;

/// Room for the timestamp and overflow control messages.
const CMSG_SPACE_BYTES: usize = 128;

fn set_int_opt(fd: RawFd, level: i32, name: i32, value: i32) -> io::Result<()> {
    // SAFETY: `value` outlives the call and its size is passed.
    let rc = unsafe {
        libc::setsockopt(
            fd,
            level,
            name,
            (&value as *const i32).cast(),
            size_of::<i32>() as libc::socklen_t,
        )
    };
    if rc < 0 {
        Err(io::Error::last_os_error())
    } else {
        Ok(())
    }
}

impl CanSocket {
    /// Opens a raw CAN socket on `iface` with receive timestamps and drop
    /// counting enabled and a large receive buffer.
    pub fn open(iface: &str) -> Result<Self, CanError> {
        let io_err = |op: &'static str| CanError::Io {
            iface: iface.to_string(),
            op,
            os_error: io::Error::last_os_error(),
        };
        // SAFETY: plain socket call.
        let raw = unsafe {
            libc::socket(
                libc::PF_CAN,
                libc::SOCK_RAW | libc::SOCK_CLOEXEC,
                libc::CAN_RAW,
            )
        };
        if raw < 0 {
            let source = io::Error::last_os_error();
            return Err(match source.raw_os_error() {
                Some(libc::EAFNOSUPPORT) | Some(libc::EPROTONOSUPPORT) => CanError::NoSocketCan {
                    iface: iface.to_string(),
                    os_error: source,
                },
                _ => CanError::Io {
                    iface: iface.to_string(),
                    op: "socket(AF_CAN)",
                    os_error: source,
                },
            });
        }
        // SAFETY: `raw` is a fresh descriptor we own.
        let fd = unsafe { OwnedFd::from_raw_fd(raw) };
        let name = std::ffi::CString::new(iface).map_err(|_| CanError::NoSuchInterface {
            iface: iface.to_string(),
        })?;
        // SAFETY: `name` is a valid C string.
        let ifindex = unsafe { libc::if_nametoindex(name.as_ptr()) };
        if ifindex == 0 || iface.len() >= libc::IFNAMSIZ {
            return Err(CanError::NoSuchInterface {
                iface: iface.to_string(),
            });
        }
        // SAFETY: all-zero is a valid sockaddr_can.
        let mut addr: libc::sockaddr_can = unsafe { zeroed() };
        addr.can_family = libc::AF_CAN as libc::sa_family_t;
        addr.can_ifindex = ifindex as i32;
        // SAFETY: `addr` is a sockaddr_can of the passed size.
        let rc = unsafe {
            libc::bind(
                fd.as_raw_fd(),
                (&addr as *const libc::sockaddr_can).cast(),
                size_of::<libc::sockaddr_can>() as libc::socklen_t,
            )
        };
        if rc < 0 {
            return Err(io_err("bind"));
        }
        let raw = fd.as_raw_fd();
        set_int_opt(raw, libc::SOL_SOCKET, libc::SO_TIMESTAMPNS, 1).map_err(|source| {
            CanError::Io {
                iface: iface.to_string(),
                op: "setsockopt(SO_TIMESTAMPNS)",
                os_error: source,
            }
        })?;
        set_int_opt(raw, libc::SOL_SOCKET, libc::SO_RXQ_OVFL, 1).map_err(|source| {
            CanError::Io {
                iface: iface.to_string(),
                op: "setsockopt(SO_RXQ_OVFL)",
                os_error: source,
            }
        })?;
        // A deep receive queue rides out scheduling hiccups; the kernel caps
        // it at rmem_max, and SO_RCVBUFFORCE (root) goes past that.
        let want = 8 << 20;
        if set_int_opt(raw, libc::SOL_SOCKET, libc::SO_RCVBUFFORCE, want).is_err() {
            let _ = set_int_opt(raw, libc::SOL_SOCKET, libc::SO_RCVBUF, want);
        }
        set_int_opt(
            raw,
            libc::SOL_CAN_RAW,
            CAN_RAW_ERR_FILTER,
            CAN_ERR_MASK as i32,
        )
        .map_err(|source| CanError::Io {
            iface: iface.to_string(),
            op: "setsockopt(CAN_RAW_ERR_FILTER)",
            os_error: source,
        })?;
        Ok(Self {
            fd,
            iface: iface.to_string(),
            drops_total: 0,
            foreign_frames: 0,
            errors: [NO_ERROR; ERROR_RING_LEN],
            errors_head: 0,
            errors_len: 0,
            errors_overwritten: 0,
        })
    }

    /// The interface this socket is bound to.
    pub fn iface(&self) -> &str {
        &self.iface
    }

    /// Cumulative kernel drop count seen so far (`SO_RXQ_OVFL`).
    pub fn drops_total(&self) -> u32 {
        self.drops_total
    }

    /// Frames received and skipped because they are not classic 11-bit data
    /// frames (extended, RTR, CAN FD). Error frames are not counted here:
    /// they are kept ([`CanSocket::take_error_frame`]).
    pub fn foreign_frames(&self) -> u64 {
        self.foreign_frames
    }

    /// The oldest error frame read and not yet taken; its `iface` is 0 (a
    /// bus of several sockets sets it).
    pub fn take_error_frame(&mut self) -> Option<ErrorFrame> {
        if self.errors_len == 0 {
            return None;
        }
        let e = self.errors[self.errors_head];
        self.errors_head = (self.errors_head + 1) % ERROR_RING_LEN;
        self.errors_len -= 1;
        Some(e)
    }

    /// Error frames overwritten in the ring before anybody took them.
    pub fn errors_overwritten(&self) -> u64 {
        self.errors_overwritten
    }

    fn keep_error(&mut self, e: ErrorFrame) {
        if self.errors_len == ERROR_RING_LEN {
            self.errors_head = (self.errors_head + 1) % ERROR_RING_LEN;
            self.errors_len -= 1;
            self.errors_overwritten += 1;
        }
        let at = (self.errors_head + self.errors_len) % ERROR_RING_LEN;
        self.errors[at] = e;
        self.errors_len += 1;
    }

    /// Whether to also receive the frames this socket sends (off by default).
    pub fn set_recv_own_msgs(&self, on: bool) -> Result<(), CanError> {
        const CAN_RAW_RECV_OWN_MSGS: i32 = 4;
        set_int_opt(
            self.fd.as_raw_fd(),
            libc::SOL_CAN_RAW,
            CAN_RAW_RECV_OWN_MSGS,
            i32::from(on),
        )
        .map_err(|e| self.err("setsockopt(CAN_RAW_RECV_OWN_MSGS)", e))
    }

    fn err(&self, op: &'static str, source: io::Error) -> CanError {
        CanError::Io {
            iface: self.iface.clone(),
            op,
            os_error: source,
        }
    }

    /// Sends one frame. A full transmit queue (`ENOBUFS`) is retried for up
    /// to about 10 ms before it is reported.
    pub fn send(&self, frame: &CanFrame) -> Result<(), CanError> {
        // SAFETY: all-zero is a valid can_frame.
        let mut raw: libc::can_frame = unsafe { zeroed() };
        raw.can_id = u32::from(frame.id);
        raw.can_dlc = frame.len.min(8);
        raw.data = frame.data;
        let mut retries = 0;
        loop {
            // SAFETY: `raw` is a can_frame of the passed size.
            let n = unsafe {
                libc::write(
                    self.fd.as_raw_fd(),
                    (&raw as *const libc::can_frame).cast(),
                    size_of::<libc::can_frame>(),
                )
            };
            if n == size_of::<libc::can_frame>() as isize {
                return Ok(());
            }
            let e = io::Error::last_os_error();
            match e.raw_os_error() {
                Some(libc::EINTR) => continue,
                Some(libc::ENOBUFS) | Some(libc::EAGAIN) if retries < 100 => {
                    retries += 1;
                    std::thread::sleep(Duration::from_micros(100));
                }
                _ => return Err(self.err("write", e)),
            }
        }
    }

    /// Writes an error-class frame (`CAN_ERR_FLAG` set, class bits and data
    /// as given): for tests on vcan, where the kernel accepts it and delivers
    /// it to the other sockets like any frame. A real controller's driver
    /// may refuse it.
    pub fn send_error_frame(&self, class_bits: u32, data: [u8; 8]) -> Result<(), CanError> {
        // SAFETY: all-zero is a valid can_frame.
        let mut raw: libc::can_frame = unsafe { zeroed() };
        raw.can_id = CAN_ERR_FLAG | (class_bits & CAN_ERR_MASK);
        raw.can_dlc = 8;
        raw.data = data;
        // SAFETY: `raw` is a can_frame of the passed size.
        let n = unsafe {
            libc::write(
                self.fd.as_raw_fd(),
                (&raw as *const libc::can_frame).cast(),
                size_of::<libc::can_frame>(),
            )
        };
        if n == size_of::<libc::can_frame>() as isize {
            Ok(())
        } else {
            Err(self.err("write (error frame)", io::Error::last_os_error()))
        }
    }

    /// Waits up to `timeout` (forever for `None`) for the next classic data
    /// frame. `Ok(None)` on timeout or when a signal interrupted the wait.
    pub fn recv(&mut self, timeout: Option<Duration>) -> Result<Option<RxFrame>, CanError> {
        // Drain without a poll while frames are queued: one syscall per frame.
        if let Some(rx) = self.recv_nonblocking()? {
            return Ok(Some(rx));
        }
        let deadline = timeout.map(|t| now_monotonic_ns().saturating_add(t.as_nanos() as u64));
        loop {
            let wait_ms = match deadline {
                None => -1,
                Some(d) => {
                    let left = d.saturating_sub(now_monotonic_ns());
                    if left == 0 {
                        return Ok(None);
                    }
                    left.div_ceil(1_000_000).min(i32::MAX as u64) as i32
                }
            };
            let mut pfd = libc::pollfd {
                fd: self.fd.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            };
            // SAFETY: one valid pollfd.
            let rc = unsafe { libc::poll(&mut pfd, 1, wait_ms) };
            if rc < 0 {
                let e = io::Error::last_os_error();
                if e.raw_os_error() == Some(libc::EINTR) {
                    return Ok(None);
                }
                return Err(self.err("poll", e));
            }
            if rc > 0
                && let Some(rx) = self.recv_nonblocking()?
            {
                return Ok(Some(rx));
            }
        }
    }

    /// Reads one queued classic data frame without waiting; foreign frames
    /// are counted and skipped, error frames kept for
    /// [`CanSocket::take_error_frame`] (so `Ok(None)` can follow a read that
    /// found only error frames).
    pub fn recv_nonblocking(&mut self) -> Result<Option<RxFrame>, CanError> {
        loop {
            // SAFETY: all-zero is a valid can_frame.
            let mut raw: libc::can_frame = unsafe { zeroed() };
            let mut cmsg_buf = [MaybeUninit::<u64>::uninit(); CMSG_SPACE_BYTES / 8];
            let mut iov = libc::iovec {
                iov_base: (&mut raw as *mut libc::can_frame).cast(),
                iov_len: size_of::<libc::can_frame>(),
            };
            // SAFETY: all-zero is a valid msghdr.
            let mut msg: libc::msghdr = unsafe { zeroed() };
            msg.msg_iov = &mut iov;
            msg.msg_iovlen = 1;
            msg.msg_control = cmsg_buf.as_mut_ptr().cast();
            msg.msg_controllen = CMSG_SPACE_BYTES as _;
            // SAFETY: msg points at live buffers of the sizes given.
            let n = unsafe { libc::recvmsg(self.fd.as_raw_fd(), &mut msg, libc::MSG_DONTWAIT) };
            if n < 0 {
                let e = io::Error::last_os_error();
                return match e.raw_os_error() {
                    Some(libc::EAGAIN) | Some(libc::EINTR) => Ok(None),
                    _ => Err(self.err("recvmsg", e)),
                };
            }
            let mut time_ns = None;
            // SAFETY: walking the control messages the kernel filled in, within
            // msg_controllen, with the libc helpers.
            unsafe {
                let mut c = libc::CMSG_FIRSTHDR(&msg);
                while !c.is_null() {
                    let h = &*c;
                    if h.cmsg_level == libc::SOL_SOCKET && h.cmsg_type == libc::SCM_TIMESTAMPNS {
                        let ts =
                            std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<libc::timespec>());
                        time_ns = Some(ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64);
                    } else if h.cmsg_level == libc::SOL_SOCKET && h.cmsg_type == libc::SO_RXQ_OVFL {
                        self.drops_total =
                            std::ptr::read_unaligned(libc::CMSG_DATA(c).cast::<u32>());
                    }
                    c = libc::CMSG_NXTHDR(&msg, c);
                }
            }
            if n as usize == size_of::<libc::can_frame>() && raw.can_id & CAN_ERR_FLAG != 0 {
                self.keep_error(ErrorFrame {
                    iface: 0,
                    time_ns: time_ns.unwrap_or_else(now_realtime_ns),
                    class_bits: raw.can_id & CAN_ERR_MASK,
                    data: raw.data,
                });
                continue;
            }
            let is_classic = n as usize == size_of::<libc::can_frame>()
                && raw.can_id & (CAN_EFF_FLAG | CAN_RTR_FLAG | CAN_ERR_FLAG) == 0
                && raw.can_dlc <= 8;
            if !is_classic {
                self.foreign_frames += 1;
                continue;
            }
            let mut data = [0u8; 8];
            let len = raw.can_dlc;
            data[..usize::from(len)].copy_from_slice(&raw.data[..usize::from(len)]);
            let frame = CanFrame {
                id: (raw.can_id & 0x7FF) as u16,
                len,
                data,
            };
            return Ok(Some(RxFrame {
                frame,
                time_ns: time_ns.unwrap_or_else(now_realtime_ns),
                drops_total: self.drops_total,
            }));
        }
    }
}

impl AsRawFd for CanSocket {
    fn as_raw_fd(&self) -> RawFd {
        self.fd.as_raw_fd()
    }
}

fn clock_ns(clock: libc::clockid_t) -> u64 {
    // SAFETY: all-zero is a valid timespec; clock_gettime fills it.
    let mut ts: libc::timespec = unsafe { zeroed() };
    // SAFETY: valid pointer to a timespec.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// `CLOCK_REALTIME` in ns since the Unix epoch: the clock of kernel receive
/// timestamps and of log times.
pub fn now_realtime_ns() -> u64 {
    clock_ns(libc::CLOCK_REALTIME)
}

/// `CLOCK_MONOTONIC` in ns: for timeouts and rates.
pub fn now_monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Sleeps until `CLOCK_REALTIME` reaches `t_ns` (absolute, so a periodic loop
/// does not drift). Returns early on a signal.
pub fn sleep_until_ns(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: valid timespec; a null remainder is allowed with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_REALTIME,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

static STOP_REQUESTED: AtomicBool = AtomicBool::new(false);

extern "C" fn on_stop_signal(_: libc::c_int) {
    STOP_REQUESTED.store(true, Ordering::SeqCst);
}

/// Set by SIGINT or SIGTERM; polled by the binaries' loops, which then finish
/// their logs cleanly. The handler only stores a flag (async-signal-safe) and
/// is installed without `SA_RESTART`, so blocking calls return `EINTR`.
#[derive(Debug, Clone)]
pub struct StopFlag {
    _shared: Arc<()>,
}

impl StopFlag {
    /// Installs the handlers for SIGINT and SIGTERM.
    pub fn install() -> io::Result<Self> {
        for sig in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: all-zero sigaction plus a handler that only touches an atomic.
            let rc = unsafe {
                let mut sa: libc::sigaction = zeroed();
                sa.sa_sigaction = on_stop_signal as *const () as libc::sighandler_t;
                libc::sigemptyset(&mut sa.sa_mask);
                libc::sigaction(sig, &sa, std::ptr::null_mut())
            };
            if rc != 0 {
                return Err(io::Error::last_os_error());
            }
        }
        Ok(Self {
            _shared: Arc::new(()),
        })
    }

    /// Whether a stop was requested.
    pub fn is_set(&self) -> bool {
        STOP_REQUESTED.load(Ordering::SeqCst)
    }

    /// Requests a stop from inside the program (e.g. a duration elapsed).
    pub fn request(&self) {
        STOP_REQUESTED.store(true, Ordering::SeqCst);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_interface_or_kernel_is_a_clear_error() {
        match CanSocket::open("nosuchcan9") {
            Err(e @ CanError::NoSuchInterface { .. }) | Err(e @ CanError::NoSocketCan { .. }) => {
                assert!(e.to_string().contains("nosuchcan9"), "{e}");
            }
            other => panic!("unexpected: {other:?}"),
        }
    }

    #[test]
    fn clocks_advance() {
        let a = now_realtime_ns();
        sleep_until_ns(a + 2_000_000);
        assert!(now_realtime_ns() >= a + 2_000_000);
        assert!(now_monotonic_ns() > 0);
    }

    /// The error ring keeps the newest [`ERROR_RING_LEN`] frames in order
    /// and counts what it overwrote (a socket on /dev/null: no CAN needed).
    #[test]
    fn error_ring_keeps_the_newest_in_order() {
        let fd: OwnedFd = std::fs::File::open("/dev/null").expect("null").into();
        let mut s = CanSocket {
            fd,
            iface: "test".into(),
            drops_total: 0,
            foreign_frames: 0,
            errors: [NO_ERROR; ERROR_RING_LEN],
            errors_head: 0,
            errors_len: 0,
            errors_overwritten: 0,
        };
        assert_eq!(s.take_error_frame(), None);
        let n = ERROR_RING_LEN as u64 + 3;
        for t in 0..n {
            s.keep_error(ErrorFrame {
                time_ns: t,
                ..NO_ERROR
            });
        }
        assert_eq!(s.errors_overwritten(), 3);
        let got: Vec<u64> =
            std::iter::from_fn(|| s.take_error_frame().map(|e| e.time_ns)).collect();
        assert_eq!(got, (3..n).collect::<Vec<_>>());
    }
}
