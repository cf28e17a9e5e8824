//! The bus the loops run against: a trait, the SocketCAN implementation and
//! an in-memory one for tests.
//!
//! The loops of `lfd-record`, `lfd-teleop` (and later `lfd-run`) only see
//! [`Bus`]: frames in with their receive time, frames out, and the clock that
//! those times are on. On the robot that is [`SocketBus`] (one or two raw CAN
//! sockets, kernel timestamps, `CLOCK_REALTIME`); in tests it is
//! [`MemoryBus`], whose clock only moves when the loop waits, so a test of a
//! ten-second recording runs in milliseconds and is deterministic.

use std::collections::VecDeque;
use std::os::fd::AsRawFd;
use std::time::Duration;

use lfd_can::CanSocket;
use lfd_rmp::CanFrame;

use crate::Error;

/// One received frame and where it came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BusFrame {
    /// Index of the interface in [`Bus::ifaces`].
    pub iface: usize,
    /// The frame.
    pub frame: CanFrame,
    /// Receive time (ns since the Unix epoch; the kernel timestamp on a socket).
    pub time_ns: u64,
    /// Cumulative kernel drop count of this interface's socket as of this frame.
    pub drops_total: u32,
}

/// Frames in and out of one or more CAN interfaces, and the clock their times
/// are on.
pub trait Bus {
    /// Interface names, in index order.
    fn ifaces(&self) -> &[String];
    /// The clock of receive times (ns since the Unix epoch).
    fn now_ns(&mut self) -> u64;
    /// Waits until [`Bus::now_ns`] reaches `t_ns` (may return early on a signal).
    fn sleep_until_ns(&mut self, t_ns: u64);
    /// Sends one frame on interface `iface`.
    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Error>;
    /// Waits up to `timeout_ns` for the next frame from any interface.
    /// `Ok(None)` on timeout or when a signal interrupted the wait.
    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Error>;
    /// Frames skipped on interface `iface` because they were not classic
    /// 11-bit data frames (extended, RTR, error, CAN FD).
    fn foreign_frames(&self, iface: usize) -> u64 {
        let _ = iface;
        0
    }
}

/// One or two SocketCAN interfaces, read with `poll` from one thread.
///
/// Interfaces are served round robin while frames are queued, so a busy
/// interface cannot starve the other; a socket found empty is not read again
/// until `poll` says it is readable, so an idle interface costs no syscalls.
#[derive(Debug)]
pub struct SocketBus {
    names: Vec<String>,
    sockets: Vec<CanSocket>,
    readable: Vec<bool>,
    next: usize,
    pollfds: Vec<libc::pollfd>,
}

impl SocketBus {
    /// Opens every interface; the first that cannot be opened is the error,
    /// and it names the interface.
    pub fn open(ifaces: &[String]) -> Result<Self, Error> {
        let mut sockets = Vec::with_capacity(ifaces.len());
        for name in ifaces {
            sockets.push(CanSocket::open(name)?);
        }
        let pollfds = sockets
            .iter()
            .map(|s| libc::pollfd {
                fd: s.as_raw_fd(),
                events: libc::POLLIN,
                revents: 0,
            })
            .collect();
        Ok(Self {
            names: ifaces.to_vec(),
            readable: vec![true; sockets.len()],
            sockets,
            next: 0,
            pollfds,
        })
    }

    fn try_read(&mut self) -> Result<Option<BusFrame>, Error> {
        let n = self.sockets.len();
        for k in 0..n {
            let i = (self.next + k) % n;
            if !self.readable[i] {
                continue;
            }
            match self.sockets[i].recv_nonblocking()? {
                Some(rx) => {
                    self.next = (i + 1) % n;
                    return Ok(Some(BusFrame {
                        iface: i,
                        frame: rx.frame,
                        time_ns: rx.time_ns,
                        drops_total: rx.drops_total,
                    }));
                }
                None => self.readable[i] = false,
            }
        }
        Ok(None)
    }
}

impl Bus for SocketBus {
    fn ifaces(&self) -> &[String] {
        &self.names
    }

    fn now_ns(&mut self) -> u64 {
        lfd_can::now_realtime_ns()
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        lfd_can::sleep_until_ns(t_ns);
    }

    fn foreign_frames(&self, iface: usize) -> u64 {
        self.sockets.get(iface).map_or(0, CanSocket::foreign_frames)
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Error> {
        let socket = self.sockets.get(iface).ok_or(Error::NoSuchIfaceIndex {
            index: iface,
            count: self.names.len(),
        })?;
        Ok(socket.send(frame)?)
    }

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Error> {
        if self.sockets.is_empty() {
            let until_ns = self.now_ns().saturating_add(timeout_ns);
            self.sleep_until_ns(until_ns);
            return Ok(None);
        }
        if let Some(f) = self.try_read()? {
            return Ok(Some(f));
        }
        let wait_ms = Duration::from_nanos(timeout_ns)
            .as_millis()
            .min(i32::MAX as u128) as i32;
        for p in &mut self.pollfds {
            p.revents = 0;
        }
        // SAFETY: `pollfds` is a live, correctly sized array of pollfd.
        let rc = unsafe {
            libc::poll(
                self.pollfds.as_mut_ptr(),
                self.pollfds.len() as libc::nfds_t,
                wait_ms,
            )
        };
        if rc < 0 {
            let e = std::io::Error::last_os_error();
            if e.raw_os_error() == Some(libc::EINTR) {
                return Ok(None);
            }
            return Err(Error::Poll { source: e });
        }
        for (flag, p) in self.readable.iter_mut().zip(&self.pollfds) {
            // An error condition is "readable" too: the read reports it.
            *flag = p.revents != 0;
        }
        self.try_read()
    }
}

/// An in-memory bus for tests: frames to deliver are queued with their
/// times, sent frames are kept, and the clock moves only when the loop
/// waits (to the next frame's time, or by the whole timeout when none is
/// due), so loops run as fast as the CPU allows and always the same way.
#[derive(Debug, Clone, Default)]
pub struct MemoryBus {
    names: Vec<String>,
    now_ns: u64,
    incoming: VecDeque<BusFrame>,
    /// Frames sent: (interface index, send time ns, frame).
    pub sent: Vec<(usize, u64, CanFrame)>,
    /// Frames sent on an interface are delivered to `recv` too (off by default),
    /// as another socket on a vcan interface would see them.
    pub loopback: bool,
}

impl MemoryBus {
    /// A bus with these interface names whose clock starts at `start_ns`.
    pub fn new(ifaces: &[&str], start_ns: u64) -> Self {
        Self {
            names: ifaces.iter().map(|s| s.to_string()).collect(),
            now_ns: start_ns,
            ..Self::default()
        }
    }

    /// Queues a frame for delivery; frames must be pushed in time order.
    pub fn push_rx(&mut self, iface: usize, time_ns: u64, frame: CanFrame, drops_total: u32) {
        self.incoming.push_back(BusFrame {
            iface,
            frame,
            time_ns,
            drops_total,
        });
    }

    /// Frames still queued.
    pub fn pending(&self) -> usize {
        self.incoming.len()
    }
}

impl Bus for MemoryBus {
    fn ifaces(&self) -> &[String] {
        &self.names
    }

    fn now_ns(&mut self) -> u64 {
        self.now_ns
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.now_ns = self.now_ns.max(t_ns);
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Error> {
        if iface >= self.names.len() {
            return Err(Error::NoSuchIfaceIndex {
                index: iface,
                count: self.names.len(),
            });
        }
        self.sent.push((iface, self.now_ns, *frame));
        if self.loopback {
            self.incoming.push_back(BusFrame {
                iface,
                frame: *frame,
                time_ns: self.now_ns,
                drops_total: 0,
            });
        }
        Ok(())
    }

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Error> {
        let deadline = self.now_ns.saturating_add(timeout_ns);
        match self.incoming.front() {
            Some(f) if f.time_ns <= deadline => {
                self.now_ns = self.now_ns.max(f.time_ns);
                Ok(self.incoming.pop_front())
            }
            _ => {
                self.now_ns = deadline;
                Ok(None)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn memory_bus_moves_time_only_when_waiting() {
        let mut bus = MemoryBus::new(&["a", "b"], 1_000);
        let f = CanFrame::with_data(0x400, [0; 8]);
        bus.push_rx(1, 5_000, f, 3);
        assert_eq!(bus.recv(1_000).expect("recv"), None);
        assert_eq!(bus.now_ns(), 2_000);
        let got = bus.recv(10_000).expect("recv").expect("frame");
        assert_eq!((got.iface, got.time_ns, got.drops_total), (1, 5_000, 3));
        assert_eq!(bus.now_ns(), 5_000);
        bus.sleep_until_ns(4_000);
        assert_eq!(bus.now_ns(), 5_000);
        bus.send(0, &f).expect("send");
        assert_eq!(bus.sent, vec![(0, 5_000, f)]);
        assert!(matches!(
            bus.send(2, &f),
            Err(Error::NoSuchIfaceIndex { index: 2, count: 2 })
        ));
    }

    #[test]
    fn missing_interface_is_named() {
        let e = SocketBus::open(&["nosuchcan7".to_string()]).expect_err("no such interface");
        assert!(e.to_string().contains("nosuchcan7"), "{e}");
    }
}
