//! Safe first runs, in process on the simulated plant (virtual clock):
//! `--max-speed-mps` / `--max-turn-radps` cap the commands (the strictest of
//! flag, bundle and profile wins), `--max-duration-s` has a default that
//! ends a run that never comes to rest, and a CAN bus-off or error-passive
//! error frame holds the robot (event, zero commands, `/can/error`) and it
//! resumes as after silence. Error frames reach the loop through the bus
//! trait here (a wrapper around the plant's bus); the vcan suite injects
//! them through a real socket (`tests/tests/vcan_robot.rs`).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use clap::Parser;
use lfd_log::execution::{POLICY_STEP_TOPIC, RUN_EVENT_TOPIC};
use lfd_log::{CAN_ERROR_TOPIC, Direction, LogReader, LogRecord};
use lfd_rmp::error_frame::{class, controller};
use lfd_rmp::{Bus, BusFrame, CanFrame, ErrorFrame, RobotProfile};
use lfd_rmp_sim::{NoiseConfig, PlantBus, PlantConfig, RmpPlant};
use lfd_robot::run::{DEFAULT_MAX_DURATION_S, RunArgs, RunSummary, prepare, replay};

const T0_NS: u64 = 1_700_000_000_000_000_000;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lfd-safe-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn fixture_bundle() -> String {
    concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fixtures/bundles/positioning-small.lfdb"
    )
    .to_string()
}

fn plant_bus() -> PlantBus {
    let plant = RmpPlant::new(
        PlantConfig::new(RobotProfile::rmp200(), 5).with_noise(NoiseConfig::level(0.0)),
    )
    .expect("plant");
    PlantBus::virtual_clock(plant, "sim0", T0_NS)
}

/// The plant's bus with error frames delivered at given times (relative to
/// the start), as a socket subscribed to error frames would.
struct ErrorInjectingBus {
    inner: PlantBus,
    errors: VecDeque<ErrorFrame>,
}

impl Bus for ErrorInjectingBus {
    type Error = <PlantBus as Bus>::Error;
    fn ifaces(&self) -> &[String] {
        self.inner.ifaces()
    }
    fn now_ns(&mut self) -> u64 {
        self.inner.now_ns()
    }
    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.inner.sleep_until_ns(t_ns)
    }
    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), Self::Error> {
        self.inner.send(iface, frame)
    }
    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, Self::Error> {
        self.inner.recv(timeout_ns)
    }
    fn take_error_frame(&mut self) -> Option<ErrorFrame> {
        let now = self.inner.now_ns();
        if self.errors.front()?.time_ns <= now {
            self.errors.pop_front()
        } else {
            None
        }
    }
}

fn run_args(out: &Path, extra: &[&str]) -> RunArgs {
    let b = fixture_bundle();
    let o = out.to_string_lossy().into_owned();
    let mut argv = vec![
        "lfd-run",
        "--iface",
        "sim0",
        "--bundle",
        &b,
        "--task",
        "positioning",
        "--goal",
        "20,0,0",
        "--out",
        &o,
    ];
    argv.extend_from_slice(extra);
    RunArgs::try_parse_from(argv).expect("parses")
}

fn run_with<B: Bus>(bus: &mut B, args: &RunArgs) -> RunSummary {
    let p = prepare(args).expect("prepared");
    let summary =
        lfd_robot::run::run(bus, p.setup, p.predictor, &p.file, &p.cfg, &|| false).expect("run");
    eprint!("{}", summary.text());
    summary
}

#[derive(Default)]
struct Contents {
    tx: Vec<(u64, CanFrame)>,
    steps: Vec<serde_json::Value>,
    events: Vec<serde_json::Value>,
    errors: Vec<(u64, serde_json::Value)>,
}

fn read_log(path: &Path) -> Contents {
    let mut c = Contents::default();
    for rec in LogReader::open(path).expect("log opens") {
        match rec.expect("record decodes") {
            LogRecord::Can {
                dir: Direction::Tx,
                time_ns,
                frame,
                ..
            } => c.tx.push((time_ns, frame)),
            LogRecord::Json { channel, value, .. } if channel == POLICY_STEP_TOPIC => {
                c.steps.push(value)
            }
            LogRecord::Json { channel, value, .. } if channel == RUN_EVENT_TOPIC => {
                c.events.push(value)
            }
            LogRecord::Json {
                channel,
                value,
                time_ns,
            } if channel == CAN_ERROR_TOPIC => c.errors.push((time_ns, value)),
            _ => {}
        }
    }
    c
}

fn velocity_counts(f: &CanFrame) -> i16 {
    i16::from_be_bytes([f.data[0], f.data[1]])
}

fn turn_counts(f: &CanFrame) -> i16 {
    i16::from_be_bytes([f.data[2], f.data[3]])
}

/// The flags cap what goes out: far below the profile's 1.2 m/s, the
/// commands stay within 0.3 m/s and 0.2 rad/s; a flag above the profile's
/// limit changes nothing (the profile wins).
#[test]
fn speed_and_turn_caps_bound_every_command() {
    let dir = temp_dir("caps");
    let out = dir.join("capped.mcap");
    let args = run_args(
        &out,
        &[
            "--max-speed-mps",
            "0.3",
            "--max-turn-radps",
            "0.2",
            "--max-duration-s",
            "6",
        ],
    );
    let p = prepare(&args).expect("prepared");
    assert_eq!(p.setup.profile().max_speed_mps, 0.3);
    assert_eq!(p.setup.profile().max_turn_rate_radps, 0.2);
    let mut bus = plant_bus();
    let summary = run_with(&mut bus, &args);
    let c = read_log(&out);
    let profile = RobotProfile::rmp200();
    let v_max = (0.3 * profile.velocity_command_counts_per_mps).ceil() as i16;
    let w_max = (0.2 * profile.turn_command_counts_per_radps).ceil() as i16;
    assert!(summary.moving_frames > 50, "{summary:?}");
    let fastest = c.tx.iter().map(|t| velocity_counts(&t.1).abs()).max();
    assert!(
        fastest.is_some_and(|v| v <= v_max && v > v_max / 2),
        "{fastest:?} vs {v_max}"
    );
    assert!(c.tx.iter().all(|t| turn_counts(&t.1).abs() <= w_max));
    assert!(replay(&out).expect("replays").is_exact());

    let loose = run_args(&dir.join("loose.mcap"), &["--max-speed-mps", "5"]);
    let p = prepare(&loose).expect("prepared");
    assert_eq!(p.setup.profile().max_speed_mps, profile.max_speed_mps);
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

/// Without `--max-duration-s`, a run that never comes to rest (the goal is
/// 20 m away) ends by itself after the default.
#[test]
fn a_run_that_never_rests_ends_at_the_default_duration() {
    let dir = temp_dir("default-end");
    let out = dir.join("long.mcap");
    let args = run_args(&out, &[]);
    assert_eq!(args.max_duration_s, DEFAULT_MAX_DURATION_S);
    let mut bus = plant_bus();
    let summary = run_with(&mut bus, &args);
    assert_eq!(summary.end_reason, "max_duration", "{summary:?}");
    assert!(
        (summary.duration_s - DEFAULT_MAX_DURATION_S).abs() < 0.2,
        "{}",
        summary.duration_s
    );
    assert!(!summary.end.is_safety_stop());
    std::fs::remove_dir_all(&dir).expect("cleanup");
}

/// Bus-off holds at once (a zero command, an event), error-passive too; a
/// warning or lost arbitration is only logged; status keeps coming, so the
/// robot drives again after the resume cycles, as after silence.
#[test]
fn bus_off_and_error_passive_hold_the_robot_and_it_resumes() {
    let dir = temp_dir("bus-error");
    let out = dir.join("errors.mcap");
    let args = run_args(&out, &["--max-duration-s", "5"]);
    let at = |s_ms: u64, class_bits: u32, byte1: u8| ErrorFrame {
        iface: 0,
        time_ns: T0_NS + s_ms * 1_000_000,
        class_bits,
        data: [0, byte1, 0, 0, 0, 0, 0, 0],
    };
    let mut bus = ErrorInjectingBus {
        inner: plant_bus(),
        errors: VecDeque::from([
            at(1_000, class::LOST_ARBITRATION, 0),
            at(1_200, class::CONTROLLER, controller::TX_WARNING),
            at(2_000, class::BUS_OFF, 0),
            at(3_500, class::CONTROLLER, controller::RX_PASSIVE),
        ]),
    };
    let summary = run_with(&mut bus, &args);
    let c = read_log(&out);
    assert_eq!(c.errors.len(), 4, "every error frame is logged");
    assert_eq!(c.errors[2].1["classes"][0], "bus_off");
    assert_eq!(c.errors[3].1["controller"][0], "rx_passive");
    let holds: Vec<usize> = c
        .events
        .iter()
        .enumerate()
        .filter(|(_, e)| e["event"] == "inputs_stale" && e["reason"] == "bus_error")
        .map(|(i, _)| i)
        .collect();
    assert_eq!(holds.len(), 2, "{:?}", c.events);
    for (n, bus_error_ms) in [(0, 2_000u64), (1, 3_500)] {
        let t_err = T0_NS + bus_error_ms * 1_000_000;
        // The first command after the error frame is a hold, sent within
        // the protocol's 10 ms gap of the previous one, not a period later.
        let k =
            c.tx.iter()
                .position(|t| t.0 >= t_err)
                .expect("a command after it");
        assert_eq!(c.tx[k].1.data, [0; 8], "hold {n}");
        assert_eq!(c.steps[k]["reason"], "bus_error", "hold {n}");
        assert!(c.tx[k].0 - t_err <= 12_000_000, "hold {n} late");
        assert!(
            c.tx[k - 1].1.data != [0; 8],
            "it was moving before hold {n}"
        );
        let resumed = c.steps[k..]
            .iter()
            .position(|s| s["mode"] == "drive")
            .expect("drives again");
        assert!(resumed >= 1, "hold {n}");
        assert!(c.tx[k..k + resumed].iter().all(|t| t.1.data == [0; 8]));
    }
    assert!(
        c.events
            .iter()
            .filter(|e| e["event"] == "inputs_fresh")
            .count()
            >= 2
    );
    assert_eq!(summary.end_reason, "max_duration");
    assert_eq!(summary.core.stale_events, 2);
    let report = replay(&out).expect("replays");
    assert!(report.is_exact(), "{report:?}");
    std::fs::remove_dir_all(&dir).expect("cleanup");
}
