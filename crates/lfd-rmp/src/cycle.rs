//! Assembly of status frames into cycles, with drop accounting.
//!
//! A cycle opens at 0x400 and closes at 0x407 or at the next 0x400. Status
//! frames that arrive with no cycle open (their 0x400 was lost) open one.
//! The 0x402 servo frame counter advances by one per cycle, so a gap in it
//! counts cycles that never arrived, even when whole cycles are lost.

use serde::{Deserialize, Serialize};

use crate::frame::{CanFrame, id};
use crate::profile::RobotProfile;
use crate::status::{
    Attitude, BatteryAndMode, CommandEcho, CuStatus, Displacement, MotorTorque, RmpMessage,
    WheelDisplacement, WheelSpeeds, decode,
};

/// One status cycle (about 10 ms of robot state). Fields are `None` when
/// their frame did not arrive.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct StatusCycle {
    /// Receive time of the first frame of the cycle (ns, caller's clock).
    pub start_time_ns: u64,
    /// Receive time of the last frame of the cycle (ns).
    pub end_time_ns: u64,
    /// 0x400 slots, raw.
    pub cycle_start: Option<[u16; 4]>,
    /// 0x401.
    pub attitude: Option<Attitude>,
    /// 0x402.
    pub wheel_speeds: Option<WheelSpeeds>,
    /// 0x403.
    pub wheel_displacement: Option<WheelDisplacement>,
    /// 0x404.
    pub displacement: Option<Displacement>,
    /// 0x405.
    pub motor_torque: Option<MotorTorque>,
    /// 0x406.
    pub battery_and_mode: Option<BatteryAndMode>,
    /// 0x407.
    pub command_echo: Option<CommandEcho>,
    /// 0x680 (not sent by every robot, not required for completeness).
    pub cu_status: Option<CuStatus>,
}

impl StatusCycle {
    /// Whether every frame 0x400..=0x407 arrived.
    pub fn is_complete(&self) -> bool {
        self.cycle_start.is_some()
            && self.attitude.is_some()
            && self.wheel_speeds.is_some()
            && self.wheel_displacement.is_some()
            && self.displacement.is_some()
            && self.motor_torque.is_some()
            && self.battery_and_mode.is_some()
            && self.command_echo.is_some()
    }

    /// Servo frame counter of this cycle, if 0x402 arrived.
    pub fn servo_frames(&self) -> Option<u16> {
        self.wheel_speeds.map(|w| w.servo_frames)
    }

    /// Whether the robot reports a fault in status word 1.
    pub fn has_fault(&self) -> bool {
        self.cu_status.is_some_and(|c| c.status_word_1.is_fault())
    }
}

/// Counters kept by the assembler. Partial success is data: callers put
/// these in logs and reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CycleStats {
    /// Cycles emitted.
    pub cycles: u64,
    /// Cycles emitted with some of 0x400..=0x407 missing.
    pub incomplete_cycles: u64,
    /// Cycles missing by the servo frame counter.
    pub dropped_cycles: u64,
    /// Cycles whose servo frame counter repeated the previous one.
    pub repeated_cycles: u64,
    /// Servo frame counter went backwards by more than half its range
    /// (robot restart or badly reordered capture).
    pub servo_resets: u64,
    /// A status identifier seen twice in one cycle (the first is kept).
    pub duplicate_frames: u64,
    /// Frames with identifiers this protocol does not know.
    pub unknown_frames: u64,
    /// Frames too short for their message.
    pub short_frames: u64,
    /// Frames of known non-status messages (commands, heartbeats).
    pub other_frames: u64,
}

/// What one pushed frame produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CycleEvent {
    /// Nothing yet.
    Pending,
    /// A cycle closed.
    Cycle(StatusCycle),
    /// A 0x400 closed the previous cycle and opened a new one.
    CycleAndOpened(StatusCycle),
}

impl CycleEvent {
    /// The closed cycle, if any.
    pub fn cycle(self) -> Option<StatusCycle> {
        match self {
            Self::Pending => None,
            Self::Cycle(c) | Self::CycleAndOpened(c) => Some(c),
        }
    }
}

/// Feeds frames in, gets cycles out. Sans-io: time is an argument.
#[derive(Debug, Clone, Default)]
pub struct CycleAssembler {
    open: Option<StatusCycle>,
    seen: u16,
    last_servo: Option<u16>,
    stats: CycleStats,
}

fn bit(frame_id: u16) -> u16 {
    1 << (frame_id - id::CYCLE_START)
}

impl CycleAssembler {
    /// A new assembler with zeroed counters.
    pub fn new() -> Self {
        Self::default()
    }

    /// The counters so far.
    pub fn stats(&self) -> CycleStats {
        self.stats
    }

    /// Decodes and pushes one raw frame.
    pub fn push_frame(
        &mut self,
        time_ns: u64,
        frame: &CanFrame,
        profile: &RobotProfile,
    ) -> CycleEvent {
        match decode(frame, profile) {
            Ok(msg) => self.push(time_ns, &msg),
            Err(_) => {
                self.stats.short_frames += 1;
                CycleEvent::Pending
            }
        }
    }

    /// Pushes one decoded message.
    pub fn push(&mut self, time_ns: u64, msg: &RmpMessage) -> CycleEvent {
        let frame_id = match msg {
            RmpMessage::CycleStart { .. } => id::CYCLE_START,
            RmpMessage::Attitude(_) => id::ATTITUDE,
            RmpMessage::WheelSpeeds(_) => id::WHEEL_SPEEDS,
            RmpMessage::WheelDisplacement(_) => id::WHEEL_DISPLACEMENT,
            RmpMessage::Displacement(_) => id::DISPLACEMENT,
            RmpMessage::MotorTorque(_) => id::MOTOR_TORQUE,
            RmpMessage::BatteryAndMode(_) => id::BATTERY_AND_MODE,
            RmpMessage::CommandEcho(_) => id::COMMAND_ECHO,
            RmpMessage::CuStatus(c) => {
                // Not part of completeness; attach to the open cycle if any.
                if let Some(open) = self.open.as_mut() {
                    open.cu_status = Some(*c);
                    open.end_time_ns = time_ns;
                }
                self.stats.other_frames += u64::from(self.open.is_none());
                return CycleEvent::Pending;
            }
            RmpMessage::Unknown { .. } => {
                self.stats.unknown_frames += 1;
                return CycleEvent::Pending;
            }
            RmpMessage::UiHeartbeat { .. }
            | RmpMessage::Command(_)
            | RmpMessage::Shutdown
            | RmpMessage::Unknown412 { .. } => {
                self.stats.other_frames += 1;
                return CycleEvent::Pending;
            }
        };

        let mut closed = None;
        if frame_id == id::CYCLE_START {
            closed = self.close();
        } else if self.seen & bit(frame_id) != 0 {
            self.stats.duplicate_frames += 1;
            return CycleEvent::Pending;
        }
        let open = self.open.get_or_insert(StatusCycle {
            start_time_ns: time_ns,
            ..StatusCycle::default()
        });
        open.end_time_ns = time_ns;
        self.seen |= bit(frame_id);
        match *msg {
            RmpMessage::CycleStart { slots } => open.cycle_start = Some(slots),
            RmpMessage::Attitude(a) => open.attitude = Some(a),
            RmpMessage::WheelSpeeds(w) => open.wheel_speeds = Some(w),
            RmpMessage::WheelDisplacement(w) => open.wheel_displacement = Some(w),
            RmpMessage::Displacement(d) => open.displacement = Some(d),
            RmpMessage::MotorTorque(t) => open.motor_torque = Some(t),
            RmpMessage::BatteryAndMode(b) => open.battery_and_mode = Some(b),
            RmpMessage::CommandEcho(c) => open.command_echo = Some(c),
            _ => {}
        }
        if frame_id == id::COMMAND_ECHO {
            return self.close().map_or(CycleEvent::Pending, CycleEvent::Cycle);
        }
        closed.map_or(CycleEvent::Pending, CycleEvent::CycleAndOpened)
    }

    /// Closes and returns the open cycle, if any (call at end of input).
    pub fn finish(&mut self) -> Option<StatusCycle> {
        self.close()
    }

    fn close(&mut self) -> Option<StatusCycle> {
        let cycle = self.open.take()?;
        self.seen = 0;
        self.stats.cycles += 1;
        if !cycle.is_complete() {
            self.stats.incomplete_cycles += 1;
        }
        if let Some(servo) = cycle.servo_frames() {
            if let Some(last) = self.last_servo {
                let delta = servo.wrapping_sub(last);
                match delta {
                    0 => self.stats.repeated_cycles += 1,
                    1..=0x7FFF => self.stats.dropped_cycles += u64::from(delta - 1),
                    _ => self.stats.servo_resets += 1,
                }
            }
            self.last_servo = Some(servo);
        }
        Some(cycle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::put_integrator_i32;

    /// The frames of one cycle in the order seen on a real bus.
    fn cycle_frames(servo: u16, yaw_counts: i32) -> Vec<CanFrame> {
        let mut disp = [0u8; 8];
        put_integrator_i32(&mut disp[4..8], yaw_counts);
        let s = servo.to_be_bytes();
        vec![
            CanFrame::with_data(0x400, [0; 8]),
            CanFrame::with_data(0x401, [0; 8]),
            CanFrame::with_data(0x688, [0; 8]),
            CanFrame::with_data(0x680, [0, 0, 0, 0x80, 0, 0, 0, 0]),
            CanFrame::with_data(0x402, [0, 0, 0, 0, 0, 0, s[0], s[1]]),
            CanFrame::with_data(0x403, [0; 8]),
            CanFrame::with_data(0x404, disp),
            CanFrame::with_data(0x414, [0; 8]),
            CanFrame::with_data(0x405, [0; 8]),
            CanFrame::with_data(0x406, [0; 8]),
            CanFrame::with_data(0x407, [0; 8]),
        ]
    }

    fn run(frames: &[CanFrame]) -> (Vec<StatusCycle>, CycleStats) {
        let p = RobotProfile::rmp200();
        let mut asm = CycleAssembler::new();
        let mut out: Vec<StatusCycle> = frames
            .iter()
            .enumerate()
            .filter_map(|(i, f)| asm.push_frame(i as u64, f, &p).cycle())
            .collect();
        out.extend(asm.finish());
        (out, asm.stats())
    }

    #[test]
    fn clean_cycles() {
        let frames: Vec<_> = (10..15).flat_map(|s| cycle_frames(s, 0)).collect();
        let (cycles, stats) = run(&frames);
        assert_eq!(cycles.len(), 5);
        assert!(
            cycles
                .iter()
                .all(|c| c.is_complete() && c.cu_status.is_some())
        );
        assert_eq!(stats.dropped_cycles, 0);
        assert_eq!(stats.unknown_frames, 5);
        assert_eq!(stats.incomplete_cycles, 0);
    }

    #[test]
    fn whole_cycles_dropped_are_counted_across_wrap() {
        let mut frames = cycle_frames(65534, 0);
        frames.extend(cycle_frames(2, 0)); // 65535, 0, 1 lost
        frames.extend(cycle_frames(3, 0));
        let (cycles, stats) = run(&frames);
        assert_eq!(cycles.len(), 3);
        assert_eq!(stats.dropped_cycles, 3);
    }

    #[test]
    fn dropped_frames_make_incomplete_cycles() {
        let mut frames = cycle_frames(1, 0);
        let mut second = cycle_frames(2, 0);
        second.retain(|f| f.id != 0x400 && f.id != 0x405); // lost start and torque
        frames.extend(second);
        let mut third = cycle_frames(3, 0);
        third.retain(|f| f.id != 0x407); // closed by the next 0x400 instead
        frames.extend(third);
        frames.extend(cycle_frames(4, 0));
        let (cycles, stats) = run(&frames);
        assert_eq!(cycles.len(), 4);
        assert_eq!(stats.incomplete_cycles, 2);
        assert_eq!(stats.dropped_cycles, 0);
        assert_eq!(cycles[1].servo_frames(), Some(2));
        assert!(cycles[1].cycle_start.is_none() && cycles[1].motor_torque.is_none());
    }

    #[test]
    fn reordered_frames_inside_a_cycle_are_fine() {
        let mut frames = cycle_frames(7, 0);
        frames.swap(1, 5); // 0x403 before 0x401
        frames.swap(4, 6); // 0x404 before 0x402
        let (cycles, stats) = run(&frames);
        assert_eq!(cycles.len(), 1);
        assert!(cycles[0].is_complete());
        assert_eq!(stats.incomplete_cycles, 0);
    }

    #[test]
    fn duplicates_and_repeats_are_counted() {
        let mut frames = cycle_frames(5, 0);
        frames.insert(2, CanFrame::with_data(0x401, [9; 8]));
        frames.extend(cycle_frames(5, 0));
        frames.extend(cycle_frames(1, 0)); // backwards: a reset
        let (cycles, stats) = run(&frames);
        assert_eq!(stats.duplicate_frames, 1);
        assert_eq!(stats.repeated_cycles, 1);
        assert_eq!(stats.servo_resets, 1);
        assert_eq!(cycles[0].attitude.map(|a| a.pitch_rad), Some(0.0));
    }

    #[test]
    fn short_frames_are_counted() {
        let frames = vec![CanFrame::new(0x402, &[1, 2]).expect("frame")];
        let (cycles, stats) = run(&frames);
        assert!(cycles.is_empty());
        assert_eq!(stats.short_frames, 1);
    }
}
