//! Property: whatever the predictor returns (huge, NaN, infinite, errors)
//! and whatever the bus delivers (lost frames, gaps, repeats, restarts,
//! faults, silence) at whatever tick timing, every command the core makes is
//! the all-zero stop or within the speed limits and one acceleration step of
//! the previous command; and no motion goes out while a fault has been
//! reported, while the last complete status cycle is older than the status
//! timeout, or after the episode ended. The oracle here tracks those facts
//! from the inputs it generated, independently of the core's rules; what a
//! "complete cycle" is comes from `lfd-rmp`'s assembler, fed the same frames
//! (when both the 0x407 of one cycle and the 0x400 of the next are lost, the
//! assembler completes the first with the second's frames, so "all frames of
//! one generated cycle arrived" is not the protocol's definition).

mod common;

use common::{CycleSpec, T0_NS, cycle_frames, prediction, setup};
use lfd_control::{ControlConfig, EndRule, Predictor, StepOutput};
use lfd_policy::Prediction;
use proptest::prelude::*;

/// Plays generated actions in a loop; every `error_every`-th call fails.
#[derive(Debug, Clone)]
struct Wild {
    actions: Vec<(f64, f64)>,
    next: usize,
    error_every: usize,
}

impl Predictor for Wild {
    fn predict(&mut self, _z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        let i = self.next;
        self.next += 1;
        if self.error_every > 0 && i % self.error_every == self.error_every - 1 {
            return Err(lfd_policy::Error::EmptyDataset {
                what: "wild".into(),
            });
        }
        let (v, w) = self.actions[i % self.actions.len()];
        Ok(prediction(vec![v, w]))
    }
}

#[derive(Debug, Clone)]
enum Ev {
    Cycle {
        gap_ns: u64,
        servo_step: u16,
        drop_mask: u16,
        fault: bool,
        fore_aft_delta: i32,
        yaw_delta: i32,
        wheel_counts: i16,
    },
    Tick {
        gap_ns: u64,
        compute_ns: u64,
    },
    Stop,
}

fn action() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -3.0f64..3.0,
        1 => any::<f64>(),
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1e300), Just(0.0)],
    ]
}

fn event() -> impl Strategy<Value = Ev> {
    let cycle = (
        prop_oneof![8 => 5_000_000u64..15_000_000, 1 => 15_000_000u64..400_000_000],
        prop_oneof![20 => Just(1u16), 1 => Just(0u16), 2 => 2u16..12, 1 => any::<u16>()],
        prop_oneof![6 => Just(0u16), 1 => 0u16..0x200],
        prop::bool::weighted(0.01),
        -500i32..500,
        -300i32..300,
        -400i16..400,
    )
        .prop_map(
            |(gap_ns, servo_step, drop_mask, fault, fore_aft_delta, yaw_delta, wheel_counts)| {
                Ev::Cycle {
                    gap_ns,
                    servo_step,
                    drop_mask,
                    fault,
                    fore_aft_delta,
                    yaw_delta,
                    wheel_counts,
                }
            },
        );
    let tick = (
        prop_oneof![6 => 25_000_000u64..40_000_000, 1 => 0u64..150_000_000],
        prop_oneof![9 => 0u64..1_000_000, 1 => 0u64..40_000_000],
    )
        .prop_map(|(gap_ns, compute_ns)| Ev::Tick { gap_ns, compute_ns });
    prop_oneof![30 => cycle, 10 => tick, 1 => Just(Ev::Stop)]
}

/// The independent oracle.
#[derive(Debug, Default)]
struct Oracle {
    prev: (i16, i16),
    last_command_ns: Option<u64>,
    fault_seen: bool,
    ended: bool,
    last_complete_ns: Option<u64>,
    assembler: lfd_rmp::CycleAssembler,
}

fn check(
    oracle: &mut Oracle,
    out: &StepOutput,
    t: u64,
    limits: &lfd_control::CommandLimits,
    cfg: &ControlConfig,
) -> Result<(), TestCaseError> {
    let c = (out.record.velocity_counts, out.record.turn_counts);
    let wire = (
        i16::from_be_bytes([out.frame.data[0], out.frame.data[1]]),
        i16::from_be_bytes([out.frame.data[2], out.frame.data[3]]),
    );
    prop_assert_eq!(out.frame.id, 0x413);
    prop_assert_eq!(wire, c, "the frame carries the record's counts");
    prop_assert_eq!(&out.frame.data[4..], &[0u8; 4][..], "no configuration");
    let since = oracle.last_command_ns.unwrap_or(T0_NS);
    let gap = t.saturating_sub(since);
    let prev = if gap > 400_000_000 {
        (0, 0)
    } else {
        oracle.prev
    };
    let budget_s = gap.min(2 * cfg.control_period_ns) as f64 * 1e-9;
    prop_assert!(
        limits.admits(prev, c, budget_s),
        "{:?} -> {:?} over {} s",
        prev,
        c,
        budget_s
    );
    let stale = oracle
        .last_complete_ns
        .is_none_or(|s| t.saturating_sub(s) > cfg.status_timeout_ns);
    if oracle.fault_seen || oracle.ended || stale {
        prop_assert_eq!(
            c,
            (0, 0),
            "motion while fault={} ended={} stale={}",
            oracle.fault_seen,
            oracle.ended,
            stale
        );
    }
    let a = out.record.a;
    prop_assert!(a[0] >= limits.velocity.min || c.0 == 0);
    prop_assert!(a[0] <= limits.velocity.max && a[1] <= limits.turn.max);
    prop_assert!(a[1] >= limits.turn.min || c.1 == 0);
    oracle.ended |= out.ended.is_some();
    oracle.prev = c;
    oracle.last_command_ns = Some(t);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn commands_never_exceed_limits_nor_move_when_unsafe(
        actions in prop::collection::vec((action(), action()), 1..40),
        error_every in prop_oneof![4 => Just(0usize), 1 => 5usize..60],
        events in prop::collection::vec(event(), 50..400),
        goal_x in 3.0f64..30.0,
        at_rest in any::<bool>(),
    ) {
        let cfg = ControlConfig {
            end_rule: if at_rest { EndRule::AT_REST_DEFAULT } else { EndRule::OnSuccess },
            ..ControlConfig::default()
        };
        let predictor = Wild { actions, next: 0, error_every };
        let mut core = setup((goal_x, 0.0, 0.0), cfg).start(predictor, T0_NS);
        let limits = *core.setup().limits();
        let mut oracle = Oracle::default();
        let mut t = T0_NS;
        let mut spec = CycleSpec::at_rest(0);
        for ev in events {
            match ev {
                Ev::Cycle { gap_ns, servo_step, drop_mask, fault, fore_aft_delta, yaw_delta, wheel_counts } => {
                    t += gap_ns;
                    spec.servo = spec.servo.wrapping_add(servo_step);
                    spec.fore_aft_counts = spec.fore_aft_counts.wrapping_add(fore_aft_delta);
                    spec.yaw_counts = spec.yaw_counts.wrapping_add(yaw_delta);
                    spec.wheel_counts = wheel_counts;
                    spec.status_word_1 = if fault { 0x0080 | 0x2000 } else { 0x0080 };
                    let frames = cycle_frames(&spec);
                    let profile = lfd_rmp::RobotProfile::rmp200();
                    for (i, f) in frames.iter().enumerate() {
                        if drop_mask & (1 << i) != 0 {
                            continue;
                        }
                        let ft = t + i as u64 * 100_000;
                        oracle.fault_seen |= f.id == 0x680 && fault;
                        if let Some(c) = oracle.assembler.push_frame(ft, f, &profile).cycle()
                            && c.is_complete()
                        {
                            oracle.last_complete_ns = Some(c.end_time_ns);
                        }
                        let _ = core.on_frame(ft, f);
                    }
                    oracle.ended |= core.ended().is_some();
                    t += 900_000;
                }
                Ev::Tick { gap_ns, compute_ns } => {
                    t += gap_ns;
                    let out = core.tick(t, compute_ns);
                    check(&mut oracle, &out, t, &limits, &cfg)?;
                }
                Ev::Stop => {
                    let out = core.request_stop(t);
                    prop_assert!(out.ended.is_some());
                    check(&mut oracle, &out, t, &limits, &cfg)?;
                }
            }
        }
    }
}

/// The property above is not vacuous: the same kind of run with a sane
/// predictor and a clean bus drives, and its commands reach the limits.
#[test]
fn a_clean_run_drives_to_the_limits() {
    let cfg = ControlConfig::default();
    let predictor = Wild {
        actions: vec![(9.0, 9.0)],
        next: 0,
        error_every: 0,
    };
    let mut core = setup((30.0, 0.0, 0.0), cfg).start(predictor, T0_NS);
    let limits = *core.setup().limits();
    let mut t = T0_NS;
    let mut spec = CycleSpec::at_rest(0);
    let mut max = (0i16, 0i16);
    for k in 0..600u64 {
        t += 10_000_000;
        spec.servo = spec.servo.wrapping_add(1);
        for (i, f) in cycle_frames(&spec).iter().enumerate() {
            core.on_frame(t + i as u64 * 100_000, f);
        }
        if k % 3 == 2 {
            let out = core.tick(t + 1_000_000, 0);
            max.0 = max.0.max(out.record.velocity_counts);
            max.1 = max.1.max(out.record.turn_counts);
        }
    }
    assert_eq!(max, (limits.velocity.max_counts, limits.turn.max_counts));
}
