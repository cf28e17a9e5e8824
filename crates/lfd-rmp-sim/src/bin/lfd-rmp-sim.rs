//! `lfd-rmp-sim`: a simulated Segway RMP on one or two SocketCAN interfaces.
//!
//! Sends 100 Hz status cycles (the same on every interface), obeys 0x413 and
//! 0x412 from any of them, and at exit writes what it did (truth file) and
//! every frame it sent (candump -L log), both atomically. The loop is
//! `lfd_rmp_sim::run_node`; this file only wires it to sockets, signals, the
//! clock and files.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, bail};
use clap::Parser;
use lfd_can::{CanError, SocketBus, StopFlag};
use lfd_rmp::{Bus, BusFrame, CanFrame, Pose2, RobotProfile, StatusWord1};
use lfd_rmp_sim::{
    AfterShutdown, NodeConfig, NodeReport, NoiseConfig, PlantConfig, RmpPlant, StopReason, run_node,
};
use serde::Serialize;

/// Format tag of the truth file.
const TRUTH_FORMAT: &str = "lfd-rmp-sim-truth/1";

#[derive(Debug, Parser)]
#[command(
    name = "lfd-rmp-sim",
    version,
    about = "A simulated Segway RMP speaking the RMP CAN protocol on SocketCAN",
    after_help = "Example (a 12 s run on vcan0, noise-free, with truth and sent-frame logs):\n  \
        lfd-rmp-sim --iface vcan0 --profile rmp200 --seed 7 --noise 0 --duration-s 12 \\\n    \
        --truth-out truth.json --sent-log sent.log\n\n\
        Without --duration-s it runs until SIGINT or SIGTERM, then writes its files."
)]
struct Args {
    /// CAN interface; give it twice for the two CU channels (same status on both).
    #[arg(long = "iface", value_name = "IFACE", default_value = "vcan0")]
    ifaces: Vec<String>,
    /// Robot profile: a built-in name (rmp200, rmp100) or a TOML file.
    #[arg(long, default_value = "rmp200")]
    profile: String,
    /// Seed of all simulated noise.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Noise level: 0 = off, 1 = the documented defaults (2 % wheel slip per
    /// cycle, 0.1 deg attitude, 0.3 deg/s rates, 0.01 N m torque).
    #[arg(long, default_value_t = 1.0)]
    noise: f64,
    /// Stop after this many seconds (else run until SIGINT/SIGTERM).
    #[arg(long, value_name = "S")]
    duration_s: Option<f64>,
    /// True start pose `x,y,theta` (m, m, rad).
    #[arg(long, value_name = "X,Y,THETA", value_parser = parse_pose, allow_hyphen_values = true)]
    start_pose: Option<Pose2>,
    /// Write the truth file (JSON) here at exit.
    #[arg(long, value_name = "FILE.json")]
    truth_out: Option<PathBuf>,
    /// Write every frame sent, in candump -L format, here at exit.
    #[arg(long, value_name = "FILE")]
    sent_log: Option<PathBuf>,
    /// Force fault bits into status word 1 at this time (s after start).
    #[arg(long, value_name = "T")]
    fault_at_s: Option<f64>,
    /// The bits --fault-at-s forces (default 0x0040, system integrity fault).
    #[arg(long, value_name = "BITS", default_value = "0x0040", value_parser = parse_bits)]
    fault_bits: u16,
    /// After a shutdown (0x412), send nothing instead of reporting power-down.
    #[arg(long)]
    silent_after_shutdown: bool,
    /// Also send a 0x688 UI heartbeat each cycle.
    #[arg(long)]
    ui_heartbeat: bool,
}

fn parse_pose(s: &str) -> Result<Pose2, String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let [x, y, t] = parts.as_slice() else {
        return Err(format!("`{s}`: expected x,y,theta"));
    };
    let num = |v: &str| match v.parse::<f64>() {
        Ok(n) if n.is_finite() => Ok(n),
        _ => Err(format!("`{s}`: `{v}` is not a finite number")),
    };
    Ok(Pose2 {
        x_m: num(x)?,
        y_m: num(y)?,
        theta_rad: num(t)?,
    })
}

fn parse_bits(s: &str) -> Result<u16, String> {
    let parsed = match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(hex) => u16::from_str_radix(hex, 16),
        None => s.parse::<u16>(),
    };
    parsed.map_err(|e| format!("`{s}`: {e}"))
}

fn seconds_to_ns(what: &str, s: f64) -> anyhow::Result<u64> {
    if !(0.0..1e9).contains(&s) {
        bail!("{what} = {s}: must be a finite number of seconds >= 0");
    }
    Ok((s * 1e9).round() as u64)
}

fn load_profile(spec: &str) -> anyhow::Result<RobotProfile> {
    // A path (has a separator or ends in .toml) is a file; else a built-in
    // name, whose error lists the known ones.
    if !(spec.contains(std::path::MAIN_SEPARATOR) || spec.ends_with(".toml")) {
        return Ok(RobotProfile::builtin(spec)?);
    }
    let text = std::fs::read_to_string(spec)
        .with_context(|| format!("reading the robot profile {spec}"))?;
    Ok(RobotProfile::from_toml(&text, spec)?)
}

/// A temporary path next to `path`, renamed onto it when complete.
fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// The candump -L log of sent frames, streamed to a temporary file through
/// a buffer (no allocation per frame) and renamed into place at the end.
struct CandumpLog {
    path: PathBuf,
    temp: PathBuf,
    out: BufWriter<File>,
    error: Option<io::Error>,
}

impl CandumpLog {
    fn create(path: PathBuf) -> anyhow::Result<Self> {
        let temp = temp_path(&path);
        let file = File::create(&temp)
            .with_context(|| format!("creating the sent-frame log {}", temp.display()))?;
        Ok(Self {
            path,
            temp,
            out: BufWriter::with_capacity(1 << 20, file),
            error: None,
        })
    }

    /// `(secs.micros) iface ID#DATA`, as `candump -L` prints it.
    fn line(&mut self, time_ns: u64, iface: &str, frame: &CanFrame) {
        if self.error.is_some() {
            return;
        }
        let mut write = || -> io::Result<()> {
            write!(
                self.out,
                "({}.{:06}) {} {:03X}#",
                time_ns / 1_000_000_000,
                time_ns % 1_000_000_000 / 1_000,
                iface,
                frame.id
            )?;
            for b in frame.payload() {
                write!(self.out, "{b:02X}")?;
            }
            self.out.write_all(b"\n")
        };
        if let Err(e) = write() {
            self.error = Some(e);
        }
    }

    fn finish(self) -> anyhow::Result<()> {
        let context = || format!("writing the sent-frame log {}", self.temp.display());
        if let Some(e) = self.error {
            let _ = std::fs::remove_file(&self.temp);
            return Err(e).with_context(context);
        }
        let file = self.out.into_inner().map_err(|e| e.into_error());
        let file = file.with_context(context)?;
        file.sync_all().with_context(context)?;
        std::fs::rename(&self.temp, &self.path)
            .with_context(|| format!("renaming the sent-frame log to {}", self.path.display()))
    }
}

/// SocketCAN (`lfd_can::SocketBus`, the robot's bus) with the frames the
/// node sends also written to a candump log when asked.
struct LoggingBus {
    inner: SocketBus,
    sent_log: Option<CandumpLog>,
}

impl Bus for LoggingBus {
    type Error = CanError;

    fn ifaces(&self) -> &[String] {
        self.inner.ifaces()
    }

    fn now_ns(&mut self) -> u64 {
        self.inner.now_ns()
    }

    fn sleep_until_ns(&mut self, t_ns: u64) {
        self.inner.sleep_until_ns(t_ns);
    }

    fn send(&mut self, iface: usize, frame: &CanFrame) -> Result<(), CanError> {
        self.inner.send(iface, frame)?;
        if let Some(log) = self.sent_log.as_mut() {
            let name = self.inner.ifaces().get(iface).map_or("", String::as_str);
            log.line(lfd_can::now_realtime_ns(), name, frame);
        }
        Ok(())
    }

    fn recv(&mut self, timeout_ns: u64) -> Result<Option<BusFrame>, CanError> {
        self.inner.recv(timeout_ns)
    }

    fn foreign_frames(&self, iface: usize) -> u64 {
        self.inner.foreign_frames(iface)
    }
}

/// The truth file: what the simulator did, for tests to compare with what a
/// recorder logged.
#[derive(Debug, Serialize)]
struct Truth<'a> {
    format: &'static str,
    software_version: &'static str,
    interfaces: &'a [String],
    profile: &'a str,
    seed: u64,
    noise_level: f64,
    noise: NoiseConfig,
    after_shutdown: AfterShutdown,
    fault_at_s: Option<f64>,
    fault_bits: u16,
    #[serde(flatten)]
    report: &'a NodeReport,
}

fn write_truth(path: &Path, truth: &Truth<'_>) -> anyhow::Result<()> {
    let temp = temp_path(path);
    let context = || format!("writing the truth file {}", temp.display());
    let file = File::create(&temp).with_context(context)?;
    let mut out = BufWriter::new(file);
    serde_json::to_writer(&mut out, truth).with_context(context)?;
    out.write_all(b"\n").with_context(context)?;
    let file = out
        .into_inner()
        .map_err(|e| e.into_error())
        .with_context(context)?;
    file.sync_all().with_context(context)?;
    std::fs::rename(&temp, path)
        .with_context(|| format!("renaming the truth file to {}", path.display()))
}

fn run() -> anyhow::Result<ExitCode> {
    let args = Args::parse();
    let profile = load_profile(&args.profile)?;
    let noise = NoiseConfig::level(args.noise);
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        bail!("--noise {}: must be a finite level >= 0", args.noise);
    }
    let duration_ns = args
        .duration_s
        .map(|s| seconds_to_ns("--duration-s", s))
        .transpose()?;
    let fault_at_ns = args
        .fault_at_s
        .map(|s| seconds_to_ns("--fault-at-s", s))
        .transpose()?;
    let mut config = PlantConfig::new(profile.clone(), args.seed).with_noise(noise);
    if let Some(pose) = args.start_pose {
        config = config.with_start_pose(pose);
    }
    config.ui_heartbeat = args.ui_heartbeat;
    config.after_shutdown = if args.silent_after_shutdown {
        AfterShutdown::GoSilent
    } else {
        AfterShutdown::ReportPowerDown
    };
    let after_shutdown = config.after_shutdown;
    let mut plant = RmpPlant::new(config)?;

    if args.ifaces.len() > 8 {
        bail!("at most 8 interfaces (got {})", args.ifaces.len());
    }
    let inner = SocketBus::open(&args.ifaces)?;
    let stop = StopFlag::install().context("installing the SIGINT/SIGTERM handlers")?;
    let sent_log = args.sent_log.clone().map(CandumpLog::create).transpose()?;
    let mut bus = LoggingBus { inner, sent_log };
    eprintln!(
        "lfd-rmp-sim: {} on {}, seed {}, noise {}; {}",
        profile.name,
        args.ifaces.join("+"),
        args.seed,
        args.noise,
        match args.duration_s {
            Some(s) => format!("running {s} s"),
            None => "running until SIGINT/SIGTERM".to_string(),
        }
    );

    let report = run_node(
        &mut plant,
        &mut bus,
        &NodeConfig {
            duration_ns,
            fault_at_ns,
            fault_bits: args.fault_bits,
        },
        &|| stop.is_set(),
    );

    // The truth first: it is what tests need most, even if the log fails.
    if let Some(path) = &args.truth_out {
        write_truth(
            path,
            &Truth {
                format: TRUTH_FORMAT,
                software_version: env!("CARGO_PKG_VERSION"),
                interfaces: &args.ifaces,
                profile: &profile.name,
                seed: args.seed,
                noise_level: args.noise,
                noise,
                after_shutdown,
                fault_at_s: args.fault_at_s,
                fault_bits: args.fault_bits,
                report: &report,
            },
        )?;
    }
    if let Some(log) = bus.sent_log.take() {
        log.finish()?;
    }
    let pose = report.final_pose;
    eprintln!(
        "lfd-rmp-sim: {} cycles sent ({} late, {} skipped), {} frames; commands {} received, {} \
         applied; final pose ({:.3} m, {:.3} m, {:.3} rad){}",
        report.cycles_sent,
        report.cycles_late,
        report.cycles_skipped,
        report.frames_sent_total,
        report.commands.received,
        report.commands.applied,
        pose.x_m,
        pose.y_m,
        pose.theta_rad,
        if report.fault_set_at_ns.is_some() && args.fault_bits & StatusWord1::FAULT_MASK != 0 {
            "; fault was set"
        } else {
            ""
        }
    );
    for (iface, ch) in args.ifaces.iter().zip(&report.channels) {
        if let Some(e) = &ch.first_send_error {
            eprintln!(
                "lfd-rmp-sim: {iface}: {} sends failed, first: {e}",
                ch.send_errors
            );
        }
    }
    match &report.stop_reason {
        StopReason::BusError { message } => bail!("receiving stopped: {message}"),
        StopReason::Duration | StopReason::StopRequested => Ok(ExitCode::SUCCESS),
    }
}

fn main() -> ExitCode {
    match run() {
        Ok(code) => code,
        Err(e) => {
            eprintln!("lfd-rmp-sim: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
