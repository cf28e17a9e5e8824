//! Shared test helpers: status frames with chosen content, scripted
//! predictors, and a core for the positioning task.

#![allow(dead_code)]

use std::collections::VecDeque;

use lfd_control::{ControlConfig, ControlCore, ControlSetup, Predictor};
use lfd_policy::Prediction;
use lfd_rmp::{CanFrame, RobotProfile, put_integrator_i32};
use lfd_task::{Positioning, Task, TaskContext};

/// Start of the test clock (ns): an ordinary Unix time.
pub const T0_NS: u64 = 1_700_000_000_000_000_000;
/// One millisecond (ns).
pub const MS: u64 = 1_000_000;

/// What one status cycle reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleSpec {
    /// Servo frame counter.
    pub servo: u16,
    /// Fore/aft integrator (counts).
    pub fore_aft_counts: i32,
    /// Yaw integrator (counts).
    pub yaw_counts: i32,
    /// Both wheels' speed (counts).
    pub wheel_counts: i16,
    /// Status word 1.
    pub status_word_1: u16,
}

impl CycleSpec {
    /// A robot at rest, motors enabled, at servo count `servo`.
    pub fn at_rest(servo: u16) -> Self {
        Self {
            servo,
            fore_aft_counts: 0,
            yaw_counts: 0,
            wheel_counts: 0,
            status_word_1: 0x0080,
        }
    }
}

fn slots(s: [u16; 4]) -> [u8; 8] {
    let mut d = [0u8; 8];
    for (i, v) in s.iter().enumerate() {
        d[2 * i..2 * i + 2].copy_from_slice(&v.to_be_bytes());
    }
    d
}

/// The frames of one cycle in bus order: 0x400, 0x401, 0x680, 0x402..0x407.
pub fn cycle_frames(c: &CycleSpec) -> Vec<CanFrame> {
    let mut disp = [0u8; 8];
    put_integrator_i32(&mut disp[0..4], c.fore_aft_counts);
    put_integrator_i32(&mut disp[4..8], c.yaw_counts);
    let w = c.wheel_counts as u16;
    vec![
        CanFrame::with_data(0x400, [0; 8]),
        CanFrame::with_data(0x401, [0; 8]),
        CanFrame::with_data(0x680, slots([1, c.status_word_1, 0, 0])),
        CanFrame::with_data(0x402, slots([w, w, 0, c.servo])),
        CanFrame::with_data(0x403, [0; 8]),
        CanFrame::with_data(0x404, disp),
        CanFrame::with_data(0x405, [0; 8]),
        CanFrame::with_data(0x406, slots([1, 0, 632, 304])),
        CanFrame::with_data(0x407, [0; 8]),
    ]
}

/// Feeds one cycle's frames, 100 us apart, starting at `time_ns`; returns
/// whether any frame asked for an urgent tick, and the events.
pub fn feed_cycle<P: Predictor>(
    core: &mut ControlCore<P>,
    time_ns: u64,
    c: &CycleSpec,
) -> (bool, Vec<lfd_control::CoreEvent>) {
    let mut urgent = false;
    let mut events = Vec::new();
    for (i, f) in cycle_frames(c).iter().enumerate() {
        let out = core.on_frame(time_ns + i as u64 * 100_000, f);
        urgent |= out.urgent;
        events.extend(out.events);
    }
    (urgent, events)
}

/// A prediction of `action` with plausible bookkeeping.
pub fn prediction(action: Vec<f64>) -> Prediction {
    Prediction {
        action,
        support_distance: 0.25,
        nearest_point_id: 7,
        predicting_point_id: 7,
        predicting_sq_distance: 0.0625,
        critique_scale: 1.0,
        sub_policy_index: Some(0),
        selection_probability: None,
    }
}

/// A predictor that always returns the same action.
#[derive(Debug, Clone)]
pub struct Constant(pub Vec<f64>);

impl Predictor for Constant {
    fn predict(&mut self, _z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        Ok(prediction(self.0.clone()))
    }

    fn sub_policy_name(&self, index: usize) -> Option<&str> {
        (index == 0).then_some("main")
    }
}

/// A predictor that plays a script of results, then repeats the last.
#[derive(Debug, Clone)]
pub struct Scripted {
    /// Results still to play.
    pub script: VecDeque<Result<Vec<f64>, lfd_policy::Error>>,
    /// The observations it was asked about.
    pub seen: Vec<Vec<f64>>,
}

impl Scripted {
    /// From a list of results.
    pub fn new(script: Vec<Result<Vec<f64>, lfd_policy::Error>>) -> Self {
        Self {
            script: script.into(),
            seen: Vec::new(),
        }
    }
}

impl Predictor for Scripted {
    fn predict(&mut self, z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        self.seen.push(z.to_vec());
        let r = if self.script.len() > 1 {
            self.script.pop_front()
        } else {
            self.script.front().cloned()
        };
        match r {
            Some(Ok(a)) => Ok(prediction(a)),
            Some(Err(e)) => Err(e),
            None => Ok(prediction(vec![0.0, 0.0])),
        }
    }
}

/// A setup for positioning towards `goal` with the rmp200 profile.
pub fn setup(goal: (f64, f64, f64), config: ControlConfig) -> ControlSetup {
    setup_with_profile(goal, config, RobotProfile::rmp200())
}

/// The same with another profile.
pub fn setup_with_profile(
    goal: (f64, f64, f64),
    config: ControlConfig,
    profile: RobotProfile,
) -> ControlSetup {
    let task = Positioning::new();
    let spec = task.action_spec();
    ControlSetup::new(
        Box::new(task),
        TaskContext::goal_pose(goal.0, goal.1, goal.2),
        profile,
        &spec,
        config,
    )
    .expect("valid setup")
}

/// 100 Hz cycles of a robot at rest, each followed one millisecond later by
/// the sensor frame `sensor(cycle_time_ns)`, and 30 Hz ticks, for
/// `duration_ns`; returns the tick outputs.
pub fn run_with_sensor<P: Predictor>(
    core: &mut ControlCore<P>,
    duration_ns: u64,
    sensor: impl Fn(u64) -> CanFrame,
) -> Vec<lfd_control::StepOutput> {
    const PERIOD_NS: u64 = 33_333_333;
    let mut outs = Vec::new();
    let (mut next_cycle, mut next_tick) = (T0_NS, T0_NS + PERIOD_NS);
    let mut servo = 0u16;
    while next_tick < T0_NS + duration_ns {
        if next_cycle <= next_tick {
            feed_cycle(core, next_cycle, &CycleSpec::at_rest(servo));
            core.on_frame(next_cycle + MS, &sensor(next_cycle));
            servo = servo.wrapping_add(1);
            next_cycle += 10 * MS;
        } else {
            outs.push(core.tick(next_tick, 0));
            next_tick += PERIOD_NS;
        }
    }
    outs
}
