//! The one plant-on-a-bus adapter: the simulated RMP on the other end of an
//! [`lfd_rmp::Bus`], so that the loops written for the robot (the runtime's
//! `run_into`, a recorder, teleop) run over it unchanged.
//!
//! The rule, the same for every caller:
//! - the plant powers up at the bus's start time and sends status cycle `n`
//!   (`n >= 1`) at `start + n * 10 ms`, its frames [`FRAME_SPACING_NS`] apart
//!   in the real bus order;
//! - plant time is bus time since the start: before the plant produces a
//!   cycle or handles a frame it is stepped exactly to that instant, so a
//!   command takes effect when it was sent, not at the next cycle;
//! - a frame sent on the bus goes to the plant at once (there is no other
//!   node), and is kept in [`PlantBus::sent`] with the plant's true pose at
//!   that instant (what a person in the room would see).
//!
//! The clock is the caller's: [`VirtualClock`] (moves only when the loop
//! waits) for simulation and tests, a real clock for the runtime's CPU
//! benchmark. Silences, forced fault bits and a stop time can be scheduled.
//!
//! A world's own sensor (a ball sensor, range-finders) is a
//! [`SensorNode`] on the same bus: after each status cycle it is asked, with
//! the cycle's time and the plant's true pose then, for a frame, which
//! follows the cycle's last frame by [`FRAME_SPACING_NS`], as a sensor on
//! the robot's bus would; it can also raise the loop's stop flag (the world
//! saw the episode end, a ball leaving the field).

use std::cell::Cell;
use std::collections::VecDeque;
use std::rc::Rc;

use lfd_rmp::{Bus, BusFrame, CanFrame, Clock, Pose2, VirtualClock};

use crate::plant::{CYCLE_NS, RmpPlant};

/// Time between two frames of a status cycle on the bus (ns): a classic
/// frame with 8 data bytes is 111 to 130 bits, 130 us at 1 Mbit/s. (At the
/// RMP's 500 kbit/s it would be twice that; the cycle's 16 frames still fit
/// in 10 ms either way, and the simulated logs keep this spacing so that
/// they stay the same byte for byte.)
pub const FRAME_SPACING_NS: u64 = 130_000;

/// A frame sent on the bus, as the plant took it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SentFrame {
    /// Bus time of the send (ns).
    pub time_ns: u64,
    /// The frame.
    pub frame: CanFrame,
    /// The plant's true pose at that instant.
    pub true_pose: Pose2,
}

/// A sensor of a world beside the RMP on the plant's bus (module
/// documentation).
pub trait SensorNode: std::fmt::Debug {
    /// The frame the sensor sends after the status cycle at `offset_ns`
    /// after the bus's start, the plant's true pose being `true_pose` then;
    /// `None` sends nothing. Setting `stop` raises [`PlantBus::stop_flag`].
    fn after_cycle(
        &mut self,
        offset_ns: u64,
        true_pose: Pose2,
        stop: &Cell<bool>,
    ) -> Option<CanFrame>;
}

/// Why a [`PlantBus`] operation failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PlantBusError {
    /// The bus has one interface, index 0.
    #[error("interface index {index} out of range (the plant bus has one)")]
    NoSuchIface {
        /// Requested index.
        index: usize,
    },
}

/// The simulated RMP on a bus (module documentation).
#[derive(Debug)]
pub struct PlantBus<C: Clock = VirtualClock> {
    names: Vec<String>,
    /// The simulated robot.
    pub plant: RmpPlant,
    clock: C,
    start_ns: u64,
    next_cycle_ns: u64,
    queue: VecDeque<BusFrame>,
    /// Every frame sent, in order.
    pub sent: Vec<SentFrame>,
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
    /// A world's sensor on the bus, asked after every status cycle.
    pub sensor: Option<Box<dyn SensorNode>>,
}

impl PlantBus<VirtualClock> {
    /// The plant on interface `iface` of a virtual clock starting at `start_ns`.
    pub fn virtual_clock(plant: RmpPlant, iface: &str, start_ns: u64) -> Self {
        Self::with_clock(plant, iface, VirtualClock { now_ns: start_ns })
    }
}

impl<C: Clock> PlantBus<C> {
    /// The plant on interface `iface`, on `clock`, starting now.
    pub fn with_clock(plant: RmpPlant, iface: &str, mut clock: C) -> Self {
        let start_ns = clock.now_ns();
        Self {
            names: vec![iface.to_owned()],
            plant,
            clock,
            start_ns,
            next_cycle_ns: start_ns + CYCLE_NS,
            queue: VecDeque::with_capacity(32),
            sent: Vec::new(),
            silence: Vec::new(),
            fault_at: None,
            stop_at: None,
            stop_flag: Rc::new(Cell::new(false)),
            sensor: None,
        }
    }

    /// The bus's start time (the plant's time zero), ns.
    pub fn start_ns(&self) -> u64 {
        self.start_ns
    }

    /// The plant's true pose now (it is stepped to the bus's time first):
    /// what a person in the room sees.
    pub fn true_pose_now(&mut self) -> Pose2 {
        let now = self.clock.now_ns();
        self.step_plant_to(now);
        self.plant.true_pose()
    }

    /// Steps the plant to bus time `t_ns` (never backwards).
    fn step_plant_to(&mut self, t_ns: u64) {
        let target = t_ns.saturating_sub(self.start_ns);
        let now = self.plant.time_ns();
        if target > now {
            self.plant.step_ns(target - now);
        }
    }

    /// Queues the next status cycle once its time is due by `until_ns` and
    /// the previous one has been delivered.
    fn generate_due(&mut self, until_ns: u64) {
        while self.queue.is_empty() && self.next_cycle_ns <= until_ns {
            let t = self.next_cycle_ns;
            self.step_plant_to(t);
            let offset = t - self.start_ns;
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
                        time_ns: t + i as u64 * FRAME_SPACING_NS,
                        drops_total: 0,
                    });
                }
            }
            if let Some(sensor) = self.sensor.as_mut() {
                let pose = self.plant.true_pose();
                if let Some(frame) = sensor.after_cycle(offset, pose, &self.stop_flag) {
                    self.queue.push_back(BusFrame {
                        iface: 0,
                        frame,
                        time_ns: t + frames.as_slice().len() as u64 * FRAME_SPACING_NS,
                        drops_total: 0,
                    });
                }
            }
            self.next_cycle_ns += CYCLE_NS;
        }
    }
}

impl<C: Clock> Bus for PlantBus<C> {
    type Error = PlantBusError;

    fn ifaces(&self) -> &[String] {
        &self.names
    }

    fn now_ns(&mut self) -> u64 {
        let now = self.clock.now_ns();
        if self
            .stop_at
            .is_some_and(|t| now >= self.start_ns.saturating_add(t))
        {
            self.stop_flag.set(true);
        }
        now
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.clock.sleep_until_ns(t_ns);
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), PlantBusError> {
        if iface != 0 {
            return Err(PlantBusError::NoSuchIface { index: iface });
        }
        let now = self.now_ns();
        // Cycles due before the send are produced first (the plant's state
        // then is what it had when the frame arrived).
        self.generate_due(now);
        self.step_plant_to(now);
        self.plant.handle_frame(frame);
        self.sent.push(SentFrame {
            time_ns: now,
            frame: *frame,
            true_pose: self.plant.true_pose(),
        });
        Ok(())
    }

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, PlantBusError> {
        let now = self.now_ns();
        let deadline = now.saturating_add(timeout_ns);
        self.generate_due(deadline);
        match self.queue.front() {
            Some(f) if f.time_ns <= deadline => {
                let t = f.time_ns;
                if t > now {
                    self.clock.sleep_until_ns(t);
                }
                Ok(self.queue.pop_front())
            }
            _ => {
                self.clock.sleep_until_ns(deadline);
                Ok(None)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PlantConfig;
    use lfd_rmp::{MotionCommand, RobotProfile, encode_motion, id};

    fn bus() -> PlantBus {
        let plant = RmpPlant::new(PlantConfig::new(RobotProfile::rmp200(), 1)).expect("plant");
        PlantBus::virtual_clock(plant, "sim0", 1_000_000_000)
    }

    #[test]
    fn cycles_come_every_10_ms_with_frames_130_us_apart() {
        let mut b = bus();
        let mut times = Vec::new();
        loop {
            let left = 1_025_000_000 - b.now_ns();
            let Some(f) = b.recv(left).expect("recv") else {
                break;
            };
            times.push((f.time_ns - 1_000_000_000, f.frame.id));
        }
        let firsts: Vec<u64> = times
            .iter()
            .filter(|(_, i)| *i == id::CYCLE_START)
            .map(|(t, _)| *t)
            .collect();
        assert_eq!(firsts, vec![10_000_000, 20_000_000]);
        assert_eq!(times[1].0 - times[0].0, FRAME_SPACING_NS);
        assert_eq!(b.now_ns(), 1_025_000_000);
    }

    #[test]
    fn a_command_takes_effect_when_sent_and_records_the_true_pose() {
        let mut b = bus();
        let profile = RobotProfile::rmp200();
        b.sleep_until_ns(1_000_000_000 + 5_000_000);
        let go = encode_motion(
            MotionCommand {
                velocity_mps: 0.5,
                turn_radps: 0.0,
            },
            &profile,
        );
        b.send(0, &go).expect("send");
        assert_eq!(b.plant.time_ns(), 5_000_000);
        assert_eq!(b.sent[0].time_ns, 1_005_000_000);
        while b.now_ns() < 1_500_000_000 {
            let left = 1_500_000_000 - b.now_ns();
            b.recv(left).expect("recv");
            if b.now_ns() >= 1_000_000_000 + 400_000_000 && b.sent.len() == 1 {
                // Keep the command alive (the plant times out commands).
                b.send(0, &go).expect("send");
            }
        }
        b.send(0, &go).expect("send");
        let last = b.sent.last().expect("sent");
        assert!(last.true_pose.x_m > 0.05, "{:?}", last.true_pose);
        assert_eq!(b.send(1, &go), Err(PlantBusError::NoSuchIface { index: 1 }));
    }

    /// A sensor that reports the true x in mm in byte 0..2 and stops the
    /// loop once the robot is past 0.1 m.
    #[derive(Debug, Default)]
    struct XSensor {
        asked: Vec<u64>,
    }

    impl SensorNode for XSensor {
        fn after_cycle(
            &mut self,
            offset_ns: u64,
            true_pose: Pose2,
            stop: &Cell<bool>,
        ) -> Option<CanFrame> {
            self.asked.push(offset_ns);
            if true_pose.x_m > 0.1 {
                stop.set(true);
            }
            let mm = (true_pose.x_m * 1000.0).round() as i16;
            Some(CanFrame::with_data(0x7B0, {
                let [a, b] = mm.to_be_bytes();
                [a, b, 0, 0, 0, 0, 0, 0]
            }))
        }
    }

    #[test]
    fn a_sensor_node_follows_each_cycle_and_can_stop_the_loop() {
        let mut b = bus();
        b.sensor = Some(Box::new(XSensor::default()));
        let profile = RobotProfile::rmp200();
        let go = encode_motion(
            MotionCommand {
                velocity_mps: 0.5,
                turn_radps: 0.0,
            },
            &profile,
        );
        let mut frames = Vec::new();
        while b.now_ns() < 1_000_000_000 + 1_000_000_000 && !b.stop_flag.get() {
            if frames.len() % 32 == 0 {
                b.send(0, &go).expect("send");
            }
            if let Some(f) = b.recv(5_000_000).expect("recv") {
                frames.push(f);
            }
        }
        assert!(b.stop_flag.get(), "the sensor stopped the loop");
        let starts: Vec<_> = frames
            .iter()
            .filter(|f| f.frame.id == id::CYCLE_START)
            .collect();
        let sensed: Vec<_> = frames.iter().filter(|f| f.frame.id == 0x7B0).collect();
        assert!(sensed.len() > 5);
        assert!(sensed.len() + 1 >= starts.len() && sensed.len() <= starts.len());
        // Each reading follows its cycle's last frame by one frame spacing,
        // before the next cycle starts.
        for (k, f) in frames.iter().enumerate().skip(1) {
            if f.frame.id == 0x7B0 {
                assert_ne!(frames[k - 1].frame.id, 0x7B0);
                assert_eq!(f.time_ns - frames[k - 1].time_ns, FRAME_SPACING_NS);
                if let Some(next) = frames.get(k + 1) {
                    assert_eq!(next.frame.id, id::CYCLE_START);
                }
            }
        }
        // The readings follow the robot forward, up to where it stopped the
        // loop (the stopping reading itself may still be queued).
        let mm: Vec<i16> = sensed
            .iter()
            .map(|f| i16::from_be_bytes([f.frame.data[0], f.frame.data[1]]))
            .collect();
        assert!(mm.windows(2).all(|w| w[0] <= w[1]), "{mm:?}");
        assert!(mm.last().is_some_and(|&x| x > 50), "{mm:?}");
    }
}
