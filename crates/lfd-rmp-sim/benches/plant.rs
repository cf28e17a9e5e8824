//! How fast the plant runs in-process (for simulated studies): 100 Hz
//! cycles per second of wall time, against a baseline in the same run (the
//! consumer decoding the same frames with lfd-rmp's cycle assembler).
//!
//! `cargo bench -p lfd-rmp-sim --bench plant`

use std::hint::black_box;
use std::time::Instant;

use lfd_rmp::{CanFrame, CycleAssembler, MotionCommand, RobotProfile, encode_motion};
use lfd_rmp_sim::{NoiseConfig, PlantConfig, RmpPlant, StatusFrames};

const CYCLES: u64 = 2_000_000;

fn plant(noise: NoiseConfig) -> RmpPlant {
    let config = PlantConfig::new(RobotProfile::rmp200(), 1).with_noise(noise);
    RmpPlant::new(config).expect("valid config")
}

fn command(k: u64) -> CanFrame {
    let t = k as f64 * 0.01;
    encode_motion(
        MotionCommand {
            velocity_mps: 0.8,
            turn_radps: (t * 0.7).sin(),
        },
        &RobotProfile::rmp200(),
    )
}

fn rate(name: &str, mut f: impl FnMut(u64)) {
    let start = Instant::now();
    for k in 0..CYCLES {
        f(k);
    }
    let s = start.elapsed().as_secs_f64();
    let per_s = CYCLES as f64 / s;
    println!(
        "{name:<44} {:>7.2} M cycles/s  {:>7.0} ns/cycle  {:>8.0}x real time",
        per_s / 1e6,
        1e9 / per_s,
        per_s / 100.0
    );
}

fn main() {
    let p = RobotProfile::rmp200();
    // Baseline: decoding and assembling one recorded cycle's frames.
    let mut recorded = plant(NoiseConfig::level(1.0));
    recorded.handle_frame(&command(0));
    let frames: StatusFrames = recorded.cycle();
    let mut asm = CycleAssembler::new();
    rate("baseline: lfd-rmp assembles one cycle", |k| {
        for f in &frames {
            black_box(asm.push_frame(k, black_box(f), &p));
        }
    });

    for (label, noise) in [
        ("noise off", NoiseConfig::OFF),
        ("noise 1", NoiseConfig::level(1.0)),
    ] {
        let mut pl = plant(noise);
        rate(
            &format!("plant step 10 ms + command at 20 Hz, {label}"),
            |k| {
                if k % 5 == 0 {
                    pl.handle_frame(&command(k));
                }
                pl.step_ns(lfd_rmp_sim::CYCLE_NS);
            },
        );
        black_box(pl.true_pose());
        let mut pl = plant(noise);
        rate(&format!("plant step + status frames, {label}"), |k| {
            if k % 5 == 0 {
                pl.handle_frame(&command(k));
            }
            black_box(pl.cycle());
        });
        let mut pl = plant(noise);
        let mut asm = CycleAssembler::new();
        rate(&format!("plant step + frames + assemble, {label}"), |k| {
            if k % 5 == 0 {
                pl.handle_frame(&command(k));
            }
            for f in &pl.cycle() {
                black_box(asm.push_frame(k, f, &p));
            }
        });
    }
}
