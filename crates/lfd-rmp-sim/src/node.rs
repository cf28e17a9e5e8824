//! The simulated RMP as a node on a bus: the 100 Hz loop of `lfd-rmp-sim`,
//! generic over the one [`Bus`] trait so tests drive it on a virtual clock
//! ([`lfd_rmp::MemoryBus`]) and the binary on SocketCAN.
//!
//! The loop itself reads no clock and touches no socket: time, sleeping,
//! sending and receiving all go through the bus.
//!
//! Schedule: cycle `k` is due at `t0 + k * 10 ms` (absolute, no drift).
//! Between deadlines the loop hands every received frame to the plant. At a
//! deadline it steps the plant 10 ms and sends the cycle's status frames on
//! every channel, frame by frame. A cycle sent more than
//! [`LATE_THRESHOLD_NS`] after its deadline counts late; a cycle whose
//! deadline passed by a whole period or more is skipped: the plant still
//! steps (so the servo frame counter advances and a recorder counts the gap
//! as dropped cycles), nothing is sent, and the report counts it. The loop
//! never sends a burst of old cycles to catch up.

use std::collections::BTreeMap;

use lfd_rmp::{Bus, Pose2};
use serde::{Deserialize, Serialize};

use crate::plant::{CYCLE_NS, CommandStats, RmpPlant};

/// A cycle sent this long after its deadline or later counts late (2 ms).
pub const LATE_THRESHOLD_NS: u64 = 2_000_000;

/// How to run the node.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NodeConfig {
    /// Stop after this much time (rounded up to whole cycles); `None` runs
    /// until the bus asks to stop.
    pub duration_ns: Option<u64>,
    /// Plant time at which to force `fault_bits` into status word 1.
    pub fault_at_ns: Option<u64>,
    /// The bits forced at `fault_at_ns`.
    pub fault_bits: u16,
}

/// Why the loop ended.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum StopReason {
    /// The configured duration elapsed.
    Duration,
    /// The bus asked to stop (a signal).
    StopRequested,
    /// Receiving failed; the message says why. The report is still valid up
    /// to that point.
    BusError {
        /// The error, as text.
        message: String,
    },
}

/// What was sent on one channel.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ChannelReport {
    /// Frames sent successfully.
    pub frames_sent_total: u64,
    /// Frames sent successfully per CAN id (keys `0x400` style).
    pub frames_sent_by_id: BTreeMap<String, u64>,
    /// Frames received on this channel (any id).
    pub frames_received: u64,
    /// Sends that failed (the frame is not counted as sent).
    pub send_errors: u64,
    /// The first send error, as text.
    pub first_send_error: Option<String>,
}

/// One point of the true-pose trace: the state a status cycle reported.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// When the cycle went out (bus clock, ns); the deadline for a skipped
    /// cycle.
    pub time_ns: u64,
    /// Servo frame counter the cycle carried: matches a recorded cycle
    /// exactly.
    pub servo_frames: u16,
    /// Whether the cycle was sent (false: skipped or silent).
    pub sent: bool,
    /// True pose x (m).
    pub x_m: f64,
    /// True pose y (m).
    pub y_m: f64,
    /// True heading (rad, continuous).
    pub theta_rad: f64,
}

/// Everything the loop did: the core of the simulator's truth file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NodeReport {
    /// Bus clock at the first deadline (ns).
    pub start_time_ns: u64,
    /// Bus clock when the loop ended (ns).
    pub end_time_ns: u64,
    /// Cycle period (ns).
    pub cycle_period_ns: u64,
    /// Lateness from which a sent cycle counts late (ns).
    pub late_threshold_ns: u64,
    /// Cycles the plant went through (sent, skipped or silent).
    pub cycles: u64,
    /// Cycles whose frames went out.
    pub cycles_sent: u64,
    /// Sent cycles that went out late.
    pub cycles_late: u64,
    /// Cycles skipped because the loop fell a whole period behind.
    pub cycles_skipped: u64,
    /// Cycles with no frames because the robot was shut down and silent.
    pub cycles_silent: u64,
    /// Worst lateness of a sent cycle (ns).
    pub max_lateness_ns: u64,
    /// Frames sent successfully over all channels.
    pub frames_sent_total: u64,
    /// Per CAN id over all channels.
    pub frames_sent_by_id: BTreeMap<String, u64>,
    /// Per channel, in channel order.
    pub channels: Vec<ChannelReport>,
    /// What the plant made of the frames it received.
    pub commands: CommandStats,
    /// Plant time at which the fault bits were forced, if they were.
    pub fault_set_at_ns: Option<u64>,
    /// Whether the robot ended shut down.
    pub shut_down: bool,
    /// True pose at start.
    pub start_pose: Pose2,
    /// True pose at the end.
    pub final_pose: Pose2,
    /// Why the loop ended.
    pub stop_reason: StopReason,
    /// The true pose of every cycle, at 100 Hz.
    pub trace: Vec<TracePoint>,
}

/// Per-channel counters kept without allocation in the loop.
struct ChannelCounters {
    by_id: Box<[u64; 0x800]>,
    received: u64,
    send_errors: u64,
    first_send_error: Option<String>,
}

fn id_map(by_id: &[u64; 0x800]) -> BTreeMap<String, u64> {
    by_id
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(i, n)| (format!("{i:#05x}"), *n))
        .collect()
}

/// Runs the simulated RMP on `bus` until the duration elapses, `stop` says
/// so (SIGINT/SIGTERM in the binary), or receiving fails. Returns the report in every case: a bus
/// failure is [`StopReason::BusError`], so the caller can still write its
/// truth file.
pub fn run_node<B: Bus>(
    plant: &mut RmpPlant,
    bus: &mut B,
    config: &NodeConfig,
    stop: &dyn Fn() -> bool,
) -> NodeReport {
    let channels = bus.ifaces().len();
    let mut counters: Vec<ChannelCounters> = (0..channels)
        .map(|_| ChannelCounters {
            by_id: Box::new([0; 0x800]),
            received: 0,
            send_errors: 0,
            first_send_error: None,
        })
        .collect();
    let total_cycles = config.duration_ns.map(|d| d.div_ceil(CYCLE_NS));
    // Preallocate the trace for a bounded run (at most a day of cycles up
    // front; longer or open-ended runs grow it amortised).
    let mut trace = Vec::with_capacity(total_cycles.unwrap_or(60 * 100).min(8_640_000) as usize);
    let start_pose = plant.true_pose();
    let (mut sent, mut late, mut skipped, mut silent, mut max_late) = (0u64, 0u64, 0u64, 0u64, 0);
    let mut fault_set_at_ns = None;
    let t0 = bus.now_ns();
    let mut k: u64 = 0;
    let stop_reason = 'cycles: loop {
        if total_cycles.is_some_and(|n| k >= n) {
            break StopReason::Duration;
        }
        if stop() {
            break StopReason::StopRequested;
        }
        let deadline = t0.saturating_add(k.saturating_mul(CYCLE_NS));
        // Commands until the deadline.
        loop {
            if stop() {
                break 'cycles StopReason::StopRequested;
            }
            let wait_ns = deadline.saturating_sub(bus.now_ns());
            match bus.recv(wait_ns) {
                Ok(Some(rx)) => {
                    if let Some(c) = counters.get_mut(rx.iface) {
                        c.received += 1;
                    }
                    plant.handle_frame(&rx.frame);
                }
                Ok(None) => break,
                Err(e) => {
                    break 'cycles StopReason::BusError {
                        message: e.to_string(),
                    };
                }
            }
        }
        bus.sleep_until_ns(deadline);
        if stop() {
            break StopReason::StopRequested;
        }
        if k > 0 {
            plant.step_ns(CYCLE_NS);
        }
        if fault_set_at_ns.is_none() && config.fault_at_ns.is_some_and(|t| plant.time_ns() >= t) {
            plant.set_fault_bits(config.fault_bits);
            fault_set_at_ns = Some(plant.time_ns());
        }
        let now = bus.now_ns();
        let lateness = now.saturating_sub(deadline);
        let pose = plant.true_pose();
        let mut point = TracePoint {
            time_ns: deadline,
            servo_frames: plant.servo_frames(),
            sent: false,
            x_m: pose.x_m,
            y_m: pose.y_m,
            theta_rad: pose.theta_rad,
        };
        k += 1;
        if lateness >= CYCLE_NS {
            skipped += 1;
            trace.push(point);
            continue;
        }
        let frames = plant.status_cycle_frames();
        if frames.is_empty() {
            silent += 1;
            trace.push(point);
            continue;
        }
        point.time_ns = now;
        point.sent = true;
        trace.push(point);
        for frame in &frames {
            for (ch, c) in counters.iter_mut().enumerate() {
                match bus.send(ch, frame) {
                    Ok(()) => c.by_id[usize::from(frame.id & 0x7FF)] += 1,
                    Err(e) => {
                        c.send_errors += 1;
                        if c.first_send_error.is_none() {
                            c.first_send_error = Some(e.to_string());
                        }
                    }
                }
            }
        }
        sent += 1;
        if lateness >= LATE_THRESHOLD_NS {
            late += 1;
        }
        max_late = max_late.max(lateness);
    };

    let mut all = Box::new([0u64; 0x800]);
    for c in &counters {
        for (a, n) in all.iter_mut().zip(c.by_id.iter()) {
            *a += n;
        }
    }
    let channel_reports: Vec<ChannelReport> = counters
        .into_iter()
        .map(|c| ChannelReport {
            frames_sent_total: c.by_id.iter().sum(),
            frames_sent_by_id: id_map(&c.by_id),
            frames_received: c.received,
            send_errors: c.send_errors,
            first_send_error: c.first_send_error,
        })
        .collect();
    NodeReport {
        start_time_ns: t0,
        end_time_ns: bus.now_ns(),
        cycle_period_ns: CYCLE_NS,
        late_threshold_ns: LATE_THRESHOLD_NS,
        cycles: k,
        cycles_sent: sent,
        cycles_late: late,
        cycles_skipped: skipped,
        cycles_silent: silent,
        max_lateness_ns: max_late,
        frames_sent_total: all.iter().sum(),
        frames_sent_by_id: id_map(&all),
        channels: channel_reports,
        commands: plant.state().commands,
        fault_set_at_ns,
        shut_down: plant.state().shut_down,
        start_pose,
        final_pose: plant.true_pose(),
        stop_reason,
        trace,
    }
}
