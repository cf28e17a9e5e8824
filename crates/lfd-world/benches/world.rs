//! How fast the positioning world runs episodes (what a simulated study
//! costs): wall time per simulated second, for a fixed 10 s scripted drive
//! with and without the MCAP log, for executions of a fitted policy through
//! the runtime's own loop (without a kept log: it is serialised into a sink
//! that keeps nothing; and with it), and for a demonstration by the
//! programmed teacher; against a baseline in the same run, the bare plant
//! producing the same 100 Hz cycles and the host assembling them (no
//! control loop, no log).
//!
//! `cargo bench -p lfd-world --bench world`

use std::hint::black_box;
use std::time::Instant;

use lfd_rmp::{CycleAssembler, MotionCommand, RobotProfile, encode_motion};
use lfd_rmp_sim::{PlantConfig, RmpPlant};
use lfd_world::{
    ControlError, ControlInput, ControlOutput, Controller, DEMONSTRATION_GOALS,
    DemonstrationTeacher, DemonstrationTeacherConfig, EpisodeSpec, NoiseConfig, PositioningWorld,
};

const REPEATS: u32 = 30;
const DRIVE_S: f64 = 10.0;

/// Drives a fixed curve for 10 s (the episode runs to its 10 s limit).
struct Curve;

impl Controller for Curve {
    fn step(&mut self, input: &ControlInput<'_>) -> Result<ControlOutput, ControlError> {
        Ok(ControlOutput::command(MotionCommand {
            velocity_mps: 0.6,
            turn_radps: 0.5 * (input.time_s * 0.7).sin(),
        }))
    }
}

fn report(name: &str, sim_s: f64, wall_s: f64, extra: &str) {
    println!(
        "{name:<46} {:>8.3} ms per simulated s  {:>7.0}x real time  {extra}",
        wall_s / sim_s * 1e3,
        sim_s / wall_s
    );
}

fn main() {
    let p = RobotProfile::rmp200();
    // Baseline: the plant's 100 Hz cycles and their assembly, nothing else.
    let cycles = (DRIVE_S * 100.0) as u64;
    let start = Instant::now();
    for r in 0..REPEATS {
        let mut plant = RmpPlant::new(
            PlantConfig::new(p.clone(), u64::from(r)).with_noise(NoiseConfig::level(1.0)),
        )
        .expect("plant");
        let mut asm = CycleAssembler::new();
        for k in 0..cycles {
            if k % 3 == 0 {
                plant.handle_frame(&encode_motion(
                    MotionCommand {
                        velocity_mps: 0.6,
                        turn_radps: 0.2,
                    },
                    &p,
                ));
            }
            for f in &plant.cycle() {
                black_box(asm.push_frame(k, f, &p));
            }
        }
    }
    report(
        "baseline: bare plant cycles + assembly",
        DRIVE_S * f64::from(REPEATS),
        start.elapsed().as_secs_f64(),
        "",
    );

    let world = PositioningWorld::positioning().expect("world");
    for (label, log) in [("no log", false), ("with MCAP log", true)] {
        let mut bytes = 0usize;
        let start = Instant::now();
        for r in 0..REPEATS {
            let mut spec =
                EpisodeSpec::demonstration(r, DEMONSTRATION_GOALS[0], u64::from(r), "script");
            spec.max_duration_s = DRIVE_S;
            spec.record_log = log;
            let res = world.run_demonstration(&spec, &mut Curve).expect("runs");
            bytes += res.log.as_ref().map_or(0, |l| l.bytes.len());
            black_box(&res);
        }
        report(
            &format!("world: scripted 10 s drive, {label}"),
            DRIVE_S * f64::from(REPEATS),
            start.elapsed().as_secs_f64(),
            &if log {
                format!(
                    "{:.0} kB per episode",
                    bytes as f64 / f64::from(REPEATS) / 1024.0
                )
            } else {
                String::new()
            },
        );
    }

    // A policy fitted on synthetic go-to-goal demonstrations, as a bundle.
    let policy = lfd_testkit::bundles::synthetic_positioning_policy(240, 5);
    let bundle = lfd_testkit::bundles::bundle_file(&policy, "rmp200");
    for (label, log) in [("no log kept", false), ("with MCAP log", true)] {
        let mut sim_s = 0.0;
        let start = Instant::now();
        for r in 0..REPEATS {
            let goal = DEMONSTRATION_GOALS[r as usize % DEMONSTRATION_GOALS.len()];
            let mut spec = EpisodeSpec::execution(r, goal, u64::from(r));
            spec.record_log = log;
            let res = world.run_execution(&spec, &policy, &bundle).expect("runs");
            sim_s += res.duration_s();
            black_box(&res);
        }
        report(
            &format!("world: policy execution (runtime loop), {label}"),
            sim_s,
            start.elapsed().as_secs_f64(),
            &format!("{:.1} s per execution", sim_s / f64::from(REPEATS)),
        );
    }

    let mut sim_s = 0.0;
    let start = Instant::now();
    for r in 0..REPEATS {
        let goal = DEMONSTRATION_GOALS[r as usize % DEMONSTRATION_GOALS.len()];
        let spec = EpisodeSpec::demonstration(r, goal, u64::from(r), "sim-teleop");
        let mut teacher =
            DemonstrationTeacher::new(DemonstrationTeacherConfig::default(), &p, u64::from(r))
                .expect("teacher");
        let res = world.run_demonstration(&spec, &mut teacher).expect("runs");
        sim_s += res.duration_s();
    }
    report(
        "world: teacher demonstration, with MCAP log",
        sim_s,
        start.elapsed().as_secs_f64(),
        &format!("{:.1} s per demonstration", sim_s / f64::from(REPEATS)),
    );
}
