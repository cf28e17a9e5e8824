//! The one bus trait every loop runs against, and the in-memory bus of tests.
//!
//! The recorder, teleop, the runtime (`lfd-run`) and the simulated RMP's node
//! loop only see [`Bus`]: frames in with their receive time, frames out, and
//! the clock those times are on. On the robot that is a SocketCAN bus
//! (`lfd-robot`'s `SocketBus`: kernel timestamps, `CLOCK_REALTIME`); beside a
//! simulated plant it is the plant-on-a-bus adapter (`lfd-rmp-sim`'s
//! `PlantBus`, a virtual clock); in tests it is [`MemoryBus`], whose clock
//! only moves when the loop waits, so a ten-second loop runs in milliseconds
//! and always the same way. This is the driver a deterministic robot runtime
//! swaps: the application above it is the same.
//!
//! Nothing here reads a clock or touches a socket.

use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

use crate::{CanFrame, ErrorFrame};

/// The protocol's shortest allowed gap between two 0x413 motion commands
/// (ns): every sender (teleop, the runtime) keeps at least this much.
pub const MIN_COMMAND_GAP_NS: u64 = 10_000_000;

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

/// Frames in and out of one or more CAN interfaces, and the clock their
/// times are on.
pub trait Bus {
    /// What a failed send or receive reports (it names the interface).
    type Error: std::error::Error + Send + Sync + 'static;
    /// Interface names, in index order.
    fn ifaces(&self) -> &[String];
    /// The clock of receive times (ns since the Unix epoch).
    fn now_ns(&mut self) -> u64;
    /// Waits until [`Bus::now_ns`] reaches `t_ns` (may return early on a signal).
    fn sleep_until_ns(&mut self, t_ns: u64);
    /// Sends one frame on interface `iface`.
    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Self::Error>;
    /// Waits up to `timeout_ns` for the next frame from any interface.
    /// `Ok(None)` on timeout or when a signal interrupted the wait.
    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Self::Error>;
    /// Frames skipped on interface `iface` because they were not classic
    /// 11-bit data frames (extended, RTR, CAN FD; error frames are kept:
    /// [`Bus::take_error_frame`]).
    fn foreign_frames(&self, iface: usize) -> u64 {
        let _ = iface;
        0
    }
    /// The oldest CAN error frame received and not yet taken (bus-off,
    /// error-passive, ...: [`ErrorFrame`]). A bus reads them alongside data
    /// frames; a loop takes them after each [`Bus::recv`]. None by default
    /// (a bus without error reporting).
    fn take_error_frame(&mut self) -> Option<ErrorFrame> {
        None
    }
}

/// The clock a bus's times are on: `CLOCK_REALTIME` on the robot
/// (`lfd-can`'s `RealtimeClock`), a [`VirtualClock`] in simulation.
pub trait Clock {
    /// Now (ns since the Unix epoch).
    fn now_ns(&mut self) -> u64;
    /// Waits until [`Clock::now_ns`] reaches `t_ns` (a virtual clock jumps).
    fn sleep_until_ns(&mut self, t_ns: u64);
}

/// A clock that moves only when waited on: runs are as fast as the CPU
/// allows and always the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct VirtualClock {
    /// Now (ns).
    pub now_ns: u64,
}

impl Clock for VirtualClock {
    fn now_ns(&mut self) -> u64 {
        self.now_ns
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.now_ns = self.now_ns.max(t_ns);
    }
}

/// Why a [`MemoryBus`] operation failed: a test asked it to, or an
/// interface index out of range.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum MemoryBusError {
    /// No interface with this index.
    #[error("interface index {index} out of range (the bus has {count})")]
    NoSuchIface {
        /// Requested index.
        index: usize,
        /// Interfaces on the bus.
        count: usize,
    },
    /// A failure the test injected.
    #[error("memory bus: {0}")]
    Injected(&'static str),
}

/// An in-memory bus on a virtual clock: frames to deliver are queued with
/// their times, sent frames are kept, and the clock moves only when the loop
/// waits (to the next frame's time, or by the whole timeout when none is
/// due). Failures, send costs and a stop time can be injected.
#[derive(Debug, Clone, Default)]
pub struct MemoryBus {
    names: Vec<String>,
    /// The virtual clock (ns).
    pub now_ns: u64,
    incoming: VecDeque<BusFrame>,
    /// Frames sent: (interface index, send time ns, frame).
    pub sent: Vec<(usize, u64, CanFrame)>,
    /// Frames sent on an interface are delivered to `recv` too (off by
    /// default), as another socket on a vcan interface would see them.
    pub loopback: bool,
    /// Virtual time each send takes (ns), to provoke late cycles.
    pub send_cost_ns: u64,
    /// Extra virtual time the send at this position in `sent` takes: a
    /// one-off stall.
    pub stall_at_send: Option<(usize, u64)>,
    /// Fail receiving once the clock reaches this.
    pub fail_recv_at_ns: Option<u64>,
    /// Interfaces whose sends fail.
    pub failing_ifaces: Vec<usize>,
    /// Raise [`MemoryBus::stop_flag`] once the clock reaches this: a
    /// SIGTERM at a known time.
    pub stop_at_ns: Option<u64>,
    /// What a loop's stop closure reads (shared, so the closure can hold it
    /// while the loop holds the bus).
    pub stop_flag: Rc<Cell<bool>>,
    /// Error frames to deliver, in time order: each is handed out by
    /// [`Bus::take_error_frame`] once the clock has reached its time.
    pub errors: VecDeque<ErrorFrame>,
}

impl MemoryBus {
    /// A bus with these interface names whose clock starts at `start_ns`.
    pub fn new(ifaces: &[&str], start_ns: u64) -> Self {
        Self {
            names: ifaces.iter().map(|s| (*s).to_owned()).collect(),
            now_ns: start_ns,
            ..Self::default()
        }
    }

    /// A bus with `count` interfaces named `mem0`, `mem1`, ...
    pub fn with_ifaces(count: usize, start_ns: u64) -> Self {
        let names: Vec<String> = (0..count).map(|i| format!("mem{i}")).collect();
        Self {
            names,
            now_ns: start_ns,
            ..Self::default()
        }
    }

    /// Queues a frame for delivery at `time_ns` (kept in time order).
    pub fn push_rx(&mut self, iface: usize, time_ns: u64, frame: CanFrame, drops_total: u32) {
        let at = self.incoming.partition_point(|f| f.time_ns <= time_ns);
        self.incoming.insert(
            at,
            BusFrame {
                iface,
                frame,
                time_ns,
                drops_total,
            },
        );
    }

    /// Queues an error frame for delivery once the clock reaches its time.
    pub fn push_error(&mut self, error: ErrorFrame) {
        let at = self.errors.partition_point(|e| e.time_ns <= error.time_ns);
        self.errors.insert(at, error);
    }

    /// Frames still queued.
    pub fn pending(&self) -> usize {
        self.incoming.len()
    }

    fn check_stop(&self) {
        if self.stop_at_ns.is_some_and(|t| self.now_ns >= t) {
            self.stop_flag.set(true);
        }
    }
}

impl Bus for MemoryBus {
    type Error = MemoryBusError;

    fn ifaces(&self) -> &[String] {
        &self.names
    }

    fn now_ns(&mut self) -> u64 {
        self.check_stop();
        self.now_ns
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.now_ns = self.now_ns.max(t_ns);
        self.check_stop();
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), MemoryBusError> {
        if iface >= self.names.len() {
            return Err(MemoryBusError::NoSuchIface {
                index: iface,
                count: self.names.len(),
            });
        }
        self.now_ns += self.send_cost_ns;
        if let Some((at, extra)) = self.stall_at_send
            && at == self.sent.len()
        {
            self.now_ns += extra;
        }
        self.check_stop();
        if self.failing_ifaces.contains(&iface) {
            return Err(MemoryBusError::Injected("send failed"));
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

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, MemoryBusError> {
        if self.fail_recv_at_ns.is_some_and(|t| self.now_ns >= t) {
            return Err(MemoryBusError::Injected("receive failed"));
        }
        let mut deadline = self.now_ns.saturating_add(timeout_ns);
        if let Some(e) = self.errors.front() {
            // A pending error frame ends the wait at its time, as a socket's
            // poll would wake for it.
            deadline = deadline.min(e.time_ns.max(self.now_ns));
        }
        let got = match self.incoming.front() {
            Some(f) if f.time_ns <= deadline => {
                self.now_ns = self.now_ns.max(f.time_ns);
                self.incoming.pop_front()
            }
            _ => {
                self.now_ns = deadline;
                None
            }
        };
        self.check_stop();
        Ok(got)
    }

    fn take_error_frame(&mut self) -> Option<ErrorFrame> {
        if self.errors.front()?.time_ns <= self.now_ns {
            self.errors.pop_front()
        } else {
            None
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
        assert_eq!(
            bus.send(2, &f),
            Err(MemoryBusError::NoSuchIface { index: 2, count: 2 })
        );
    }

    #[test]
    fn deliveries_keep_time_order_and_injected_failures_fire() {
        let mut bus = MemoryBus::with_ifaces(1, 0);
        let f = CanFrame::with_data(0x401, [1; 8]);
        bus.push_rx(0, 300, f, 0);
        bus.push_rx(0, 100, f, 0);
        assert_eq!(bus.recv(1_000).expect("recv").map(|r| r.time_ns), Some(100));
        bus.stop_at_ns = Some(250);
        bus.fail_recv_at_ns = Some(300);
        bus.failing_ifaces = vec![0];
        assert_eq!(bus.recv(1_000).expect("recv").map(|r| r.time_ns), Some(300));
        assert!(bus.stop_flag.get());
        assert_eq!(bus.recv(1), Err(MemoryBusError::Injected("receive failed")));
        assert_eq!(
            bus.send(0, &f),
            Err(MemoryBusError::Injected("send failed"))
        );
    }

    #[test]
    fn error_frames_are_delivered_at_their_time_and_wake_a_wait() {
        let mut bus = MemoryBus::with_ifaces(1, 0);
        let e = ErrorFrame {
            iface: 0,
            time_ns: 500,
            class_bits: crate::error_frame::class::BUS_OFF,
            data: [0; 8],
        };
        bus.push_error(e);
        bus.push_rx(0, 900, CanFrame::with_data(0x400, [0; 8]), 0);
        assert_eq!(bus.take_error_frame(), None, "not yet due");
        assert_eq!(bus.recv(10_000).expect("recv"), None, "woken by the error");
        assert_eq!(bus.now_ns, 500);
        assert_eq!(bus.take_error_frame(), Some(e));
        assert_eq!(bus.take_error_frame(), None);
        assert_eq!(
            bus.recv(10_000).expect("recv").map(|f| f.time_ns),
            Some(900)
        );
    }
}
