//! SocketCAN behind the one bus trait ([`lfd_rmp::Bus`]): [`SocketBus`],
//! one or more raw CAN sockets with kernel timestamps on `CLOCK_REALTIME`,
//! and [`RealtimeClock`]. The loops of `lfd-record`, `lfd-teleop`, `lfd-run`
//! and the simulated RMP's node only see the trait; in tests they run on
//! `lfd_rmp::MemoryBus`, whose clock only moves when the loop waits.

use std::os::fd::AsRawFd;
use std::time::Duration;

use lfd_rmp::{Bus, BusFrame, CanFrame, Clock};

use crate::{CanError, CanSocket};

/// `CLOCK_REALTIME`, the clock of kernel receive timestamps, with absolute
/// sleeps.
#[derive(Debug, Clone, Copy, Default)]
pub struct RealtimeClock;

impl Clock for RealtimeClock {
    fn now_ns(&mut self) -> u64 {
        crate::now_realtime_ns()
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        crate::sleep_until_ns(t_ns);
    }
}

/// SocketCAN interfaces (one or two on the robot), read with `poll` from one
/// thread.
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
    pub fn open(ifaces: &[String]) -> Result<Self, CanError> {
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

    /// The sockets, in interface order (to set socket options).
    pub fn sockets(&self) -> &[CanSocket] {
        &self.sockets
    }

    fn try_read(&mut self) -> Result<Option<BusFrame>, CanError> {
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
    type Error = CanError;

    fn ifaces(&self) -> &[String] {
        &self.names
    }

    fn now_ns(&mut self) -> u64 {
        crate::now_realtime_ns()
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        crate::sleep_until_ns(t_ns);
    }

    fn foreign_frames(&self, iface: usize) -> u64 {
        self.sockets.get(iface).map_or(0, CanSocket::foreign_frames)
    }

    fn take_error_frame(&mut self) -> Option<lfd_rmp::ErrorFrame> {
        self.sockets.iter_mut().enumerate().find_map(|(i, s)| {
            s.take_error_frame().map(|mut e| {
                e.iface = i;
                e
            })
        })
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), CanError> {
        let socket = self
            .sockets
            .get(iface)
            .ok_or_else(|| CanError::NoSuchInterface {
                iface: format!("#{iface} (the bus has {})", self.names.len()),
            })?;
        socket.send(frame)
    }

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, CanError> {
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
            return Err(CanError::Io {
                iface: self.names.join(","),
                op: "poll",
                os_error: e,
            });
        }
        for (flag, p) in self.readable.iter_mut().zip(&self.pollfds) {
            // An error condition is "readable" too: the read reports it.
            *flag = p.revents != 0;
        }
        self.try_read()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_interface_is_named() {
        let e = SocketBus::open(&["nosuchcan7".to_string()]).expect_err("no such interface");
        assert!(e.to_string().contains("nosuchcan7"), "{e}");
    }
}
