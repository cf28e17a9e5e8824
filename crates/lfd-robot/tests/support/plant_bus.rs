//! The simulated RMP plant (`lfd-sim`) behind the [`Bus`] trait, for the
//! runtime's in-process tests and its benchmark: 100 Hz status cycles from
//! the plant, 0x413 frames sent on the bus handed to the plant. On a virtual
//! clock (moves only when the loop waits, so runs are fast and
//! deterministic) or on the real clock (the benchmark's CPU measurement).
//! Status can be silenced over intervals and fault bits forced at a time.

#![allow(dead_code)]

use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

use lfd_rmp::CanFrame;
use lfd_robot::Error;
use lfd_robot::bus::{Bus, BusFrame};
use lfd_sim::{CYCLE_NS, RmpPlant};

/// Gap between the frames of one status cycle (ns).
const FRAME_GAP_NS: u64 = 20_000;

/// The plant on a bus.
#[derive(Debug)]
pub struct PlantBus {
    names: Vec<String>,
    /// The simulated robot.
    pub plant: RmpPlant,
    realtime: bool,
    now_ns: u64,
    start_ns: u64,
    next_cycle_ns: u64,
    cycles: u64,
    queue: VecDeque<BusFrame>,
    /// Every frame sent: (bus time, frame).
    pub sent: Vec<(u64, CanFrame)>,
    /// Intervals `[from, to)` after the start (ns) whose cycles are not
    /// delivered (the plant still runs).
    pub silence: Vec<(u64, u64)>,
    /// Force these status word 1 bits from this time after the start (ns).
    pub fault_at: Option<(u64, u16)>,
    /// Raise [`PlantBus::stop_flag`] at this time after the start (ns): a
    /// SIGTERM at a known time.
    pub stop_at: Option<u64>,
    /// What a loop's stop closure reads.
    pub stop_flag: Rc<Cell<bool>>,
}

impl PlantBus {
    fn new(plant: RmpPlant, realtime: bool, start_ns: u64) -> Self {
        Self {
            names: vec!["sim0".into()],
            plant,
            realtime,
            now_ns: start_ns,
            start_ns,
            next_cycle_ns: start_ns,
            cycles: 0,
            queue: VecDeque::with_capacity(16),
            sent: Vec::new(),
            silence: Vec::new(),
            fault_at: None,
            stop_at: None,
            stop_flag: Rc::new(Cell::new(false)),
        }
    }

    /// On a virtual clock starting at `start_ns`.
    pub fn virtual_clock(plant: RmpPlant, start_ns: u64) -> Self {
        Self::new(plant, false, start_ns)
    }

    /// On `CLOCK_REALTIME`, starting now.
    pub fn realtime(plant: RmpPlant) -> Self {
        Self::new(plant, true, lfd_can::now_realtime_ns())
    }

    /// Queues the next status cycle once its time is due by `until_ns` and
    /// the previous one has been delivered.
    fn generate_due(&mut self, until_ns: u64) {
        while self.queue.is_empty() && self.next_cycle_ns <= until_ns {
            if self.cycles > 0 {
                self.plant.step_ns(CYCLE_NS);
            }
            let offset = self.next_cycle_ns - self.start_ns;
            if let Some((at, bits)) = self.fault_at
                && offset >= at
            {
                self.plant.set_fault_bits(bits);
            }
            let frames = self.plant.status_cycle_frames();
            let silent = self.silence.iter().any(|&(a, b)| (a..b).contains(&offset));
            if !silent {
                for (i, f) in frames.as_slice().iter().enumerate() {
                    self.queue.push_back(BusFrame {
                        iface: 0,
                        frame: *f,
                        time_ns: self.next_cycle_ns + i as u64 * FRAME_GAP_NS,
                        drops_total: 0,
                    });
                }
            }
            self.cycles += 1;
            self.next_cycle_ns += CYCLE_NS;
        }
    }

    fn wait_until(&mut self, t_ns: u64) {
        if self.realtime {
            lfd_can::sleep_until_ns(t_ns);
        } else {
            self.now_ns = self.now_ns.max(t_ns);
        }
    }
}

impl Bus for PlantBus {
    fn ifaces(&self) -> &[String] {
        &self.names
    }

    fn now_ns(&mut self) -> u64 {
        let now = if self.realtime {
            lfd_can::now_realtime_ns()
        } else {
            self.now_ns
        };
        if self
            .stop_at
            .is_some_and(|t| now >= self.start_ns.saturating_add(t))
        {
            self.stop_flag.set(true);
        }
        now
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.wait_until(t_ns);
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Error> {
        if iface != 0 {
            return Err(Error::NoSuchIfaceIndex {
                index: iface,
                count: 1,
            });
        }
        let now = self.now_ns();
        self.plant.handle_frame(frame);
        self.sent.push((now, *frame));
        Ok(())
    }

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Error> {
        let now = self.now_ns();
        let deadline = now.saturating_add(timeout_ns);
        self.generate_due(deadline);
        match self.queue.front() {
            Some(f) if f.time_ns <= deadline => {
                let t = f.time_ns;
                if t > now {
                    self.wait_until(t);
                }
                Ok(self.queue.pop_front())
            }
            _ => {
                self.wait_until(deadline);
                Ok(None)
            }
        }
    }
}
