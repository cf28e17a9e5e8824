//! The runtime's per-step work at 15,000 points, its memory, and its CPU
//! load at 30 Hz. Run on one core:
//!
//!     taskset -c 0 cargo bench -p lfd-robot --bench run_step
//!
//! The parent process fits an LWR policy on 15,000 synthetic positioning
//! demonstration points (100 demonstrations of 150 steps by the programmed
//! go-to-goal teacher of `lfd_policy::synthetic`; LOOCV bandwidth), writes
//! it as a bundle under `target/lfd-bench/`, and starts itself as a child
//! that does what `lfd-run` does, so the child's memory is the runtime's:
//!
//! 1. Step latency, closed loop: the simulated RMP (in process, not timed)
//!    makes 100 Hz status cycles; per 30 Hz step the timed work is feeding
//!    the step's 3-4 cycles of frames to the core (decode, assemble,
//!    odometry) and one tick (staleness and success checks, the task's
//!    observation, the prediction, limits, 0x413 encoding, the step
//!    record). The plant obeys the command, and each episode that reaches
//!    its goal starts another, so queries follow the policy's own path.
//!    Baselines in the same run: the same loop with a constant predictor
//!    (the core without prediction), and the prediction alone on the same
//!    observations.
//! 2. CPU at 30 Hz: the real `lfd-run` loop (`lfd_robot::run::run`: log
//!    writer with zstd chunks to a file, the core, the bundle attached) on
//!    the real clock for 10 s against the in-process plant, CPU time from
//!    `getrusage` over wall time; baseline: the same with the constant
//!    predictor. The plant's own work (100 Hz cycles) is included in both.
//! 3. Memory: the child's peak resident set (`VmHWM`) after both.
//! 4. Per policy kind (a third child; `-- --kinds-only` runs just this): the
//!    same 15,000 points as an `lwr`, a `bc`, an `fps` (primitives by the
//!    goal's side, a feedback sub-policy from the last 10 demonstrations)
//!    and a `dwl` policy (three interleaved sources), each run through
//!    `lfd_control::PolicyPredictor` as `lfd-run` runs it (dwl draws its
//!    source every step); step latency of the closed loop as in 1, and the
//!    prediction alone (`predict_sampled`) on the same observations. Twice:
//!    on the positioning task (3-D), and on a bench task that appends the
//!    measured speeds and the bearing's sine (6-D, the policy core bench's
//!    dimension; the same demonstrations lifted to it).
//!
//! Not in these numbers: the SocketCAN syscalls (this machine has no CAN;
//! the vcan suite runs the binary).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Instant;

use lfd_control::{ControlConfig, ControlSetup, PolicyPredictor, Predictor};
use lfd_log::Goal;
use lfd_policy::synthetic::{SplitMix64, positioning_demonstrations};
use lfd_policy::{
    BundleInfo, KernelScales, LwrPolicy, Policy, PolicyKind, Prediction, Selector, SubPolicy,
    SubPolicyRole, SupportReport, default_bandwidth_grid, loocv,
};
use lfd_rmp::{CanFrame, RobotProfile};
use lfd_rmp_sim::PlantBus;
use lfd_rmp_sim::{NoiseConfig, PlantConfig, RmpPlant};
use lfd_robot::run::{RunConfig, load_bundle};
use lfd_task::{Positioning, Task, TaskContext};

const T0_NS: u64 = 1_700_000_000_000_000_000;
const STEPS: usize = 6_000;
const WARMUP: usize = 300;
const CPU_SECONDS: u64 = 10;

fn out_dir() -> PathBuf {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../target/lfd-bench");
    std::fs::create_dir_all(&d).expect("bench output dir");
    d
}

fn goals(n: usize, seed: u64) -> Vec<(f64, f64, f64)> {
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            (
                rng.range(1.0, 4.0),
                rng.range(-3.0, 3.0),
                rng.range(-1.5, 1.5),
            )
        })
        .collect()
}

/// Fits the 15,000-point policy and writes two bundles: the LOOCV bandwidth
/// (`path`), and the widest bandwidth of the LOOCV grid (`wide`), which
/// makes every prediction visit many more points: the slow case.
fn fit_bundles(path: &Path, wide: &Path) {
    let task = Positioning::new();
    let t = Instant::now();
    let demos = positioning_demonstrations(&task, &goals(100, 77), 150, 3).expect("demos");
    assert_eq!(demos.len(), 15_000);
    let scales = KernelScales::from_datasets(&[&demos]).expect("scales");
    let support = SupportReport::compute(&demos, &scales)
        .expect("support")
        .stats;
    let cv = loocv(&demos, &scales, &default_bandwidth_grid(&support)).expect("loocv");
    let fit_s = t.elapsed().as_secs_f64();
    let widest = default_bandwidth_grid(&support)
        .into_iter()
        .fold(0.0, f64::max);
    for (bandwidth, out) in [(cv.best_bandwidth, path), (widest, wide)] {
        let lwr =
            LwrPolicy::fit_with_scales(demos.clone(), scales.clone(), bandwidth).expect("fit");
        let policy = Policy::new(
            &task,
            vec![SubPolicy::lwr("demo", SubPolicyRole::Single, lwr)],
            Selector::Single,
        )
        .expect("policy");
        let bytes = policy
            .to_bundle_bytes(&BundleInfo {
                software_version: "run_step bench".into(),
                robot_profile: Some("rmp200".into()),
                provenance: Vec::new(),
                dwl_history: Vec::new(),
            })
            .expect("bundle");
        let tmp = out.with_extension("tmp");
        std::fs::write(&tmp, &bytes).expect("write bundle");
        std::fs::rename(&tmp, out).expect("rename bundle");
        println!(
            "15,000 points, bandwidth {bandwidth:.4}: bundle {} bytes at {}",
            bytes.len(),
            out.display()
        );
    }
    println!("demonstrations, scales, support and LOOCV took {fit_s:.1} s");
}

/// A predictor with no work: the core's own cost.
#[derive(Debug)]
struct Constant;

impl Predictor for Constant {
    fn predict(&mut self, _z: &[f64]) -> Result<Prediction, lfd_policy::Error> {
        Ok(Prediction {
            action: vec![0.4, 0.2],
            support_distance: 0.0,
            nearest_point_id: 0,
            predicting_point_id: 0,
            predicting_sq_distance: 0.0,
            critique_scale: 1.0,
            sub_policy_index: Some(0),
            selection_probability: None,
        })
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn setup(goal: (f64, f64, f64), spec: &lfd_task::ActionSpec) -> ControlSetup {
    setup_for(Box::new(Positioning::new()), goal, spec)
}

fn setup_for(
    task: Box<dyn Task>,
    goal: (f64, f64, f64),
    spec: &lfd_task::ActionSpec,
) -> ControlSetup {
    ControlSetup::new(
        task,
        TaskContext::goal_pose(goal.0, goal.1, goal.2),
        RobotProfile::rmp200(),
        spec,
        ControlConfig::default(),
    )
    .expect("setup")
}

/// CPU time of this thread (s): excludes time the thread was preempted, so
/// a loaded machine shows in the wall-clock figures but not in these.
fn thread_cpu_s() -> f64 {
    // SAFETY: all-zero is a valid timespec.
    let mut ts: libc::timespec = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointer to a timespec.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

/// Step latencies of a closed loop.
struct Latencies {
    /// Wall clock (us, sorted).
    wall: Vec<f64>,
    /// Thread CPU time (us, sorted).
    cpu: Vec<f64>,
    /// The observations queried.
    queries: Vec<Vec<f64>>,
    /// Episodes run.
    episodes: usize,
}

/// Closed-loop step latencies, the observations queried, and the episodes
/// run.
fn closed_loop<P: Predictor>(make: impl FnMut() -> P, spec: &lfd_task::ActionSpec) -> Latencies {
    closed_loop_on(&|| Box::new(Positioning::new()), make, spec)
}

/// [`closed_loop`] with the task `task` makes (the 6-D bench task).
fn closed_loop_on<P: Predictor>(
    task: &dyn Fn() -> Box<dyn Task>,
    mut make: impl FnMut() -> P,
    spec: &lfd_task::ActionSpec,
) -> Latencies {
    let mut plant = RmpPlant::new(
        PlantConfig::new(RobotProfile::rmp200(), 9).with_noise(NoiseConfig::level(1.0)),
    )
    .expect("plant");
    let targets = goals(64, 5);
    let period_ns = ControlConfig::default().control_period_ns;
    let mut lat = Vec::with_capacity(STEPS + WARMUP);
    let mut cpu = Vec::with_capacity(STEPS + WARMUP);
    let mut queries = Vec::with_capacity(STEPS + WARMUP);
    let mut frames: Vec<(u64, CanFrame)> = Vec::with_capacity(64);
    let mut t_cycle = T0_NS;
    let mut t_step = T0_NS;
    let mut episodes = 0;
    while lat.len() < STEPS + WARMUP {
        let goal = targets[episodes % targets.len()];
        episodes += 1;
        let mut core = setup_for(task(), goal, spec).start(make(), t_step);
        let mut steps_this_episode = 0;
        loop {
            t_step += period_ns;
            frames.clear();
            while t_cycle <= t_step {
                for (i, f) in plant.cycle().as_slice().iter().enumerate() {
                    frames.push((t_cycle + i as u64 * 20_000, *f));
                }
                t_cycle += 10_000_000;
            }
            let c0 = thread_cpu_s();
            let t = Instant::now();
            for (ft, f) in &frames {
                black_box(core.on_frame(*ft, f));
            }
            let out = core.tick(t_step, 0);
            let dt_us = t.elapsed().as_secs_f64() * 1e6;
            cpu.push((thread_cpu_s() - c0) * 1e6);
            if let Some(z) = &out.record.z {
                queries.push(z.clone());
            }
            plant.handle_frame(&out.frame);
            lat.push(dt_us);
            steps_this_episode += 1;
            if out.ended.is_some() || steps_this_episode > 600 || lat.len() >= STEPS + WARMUP {
                break;
            }
        }
    }
    let mut wall = lat.split_off(WARMUP);
    wall.sort_by(f64::total_cmp);
    let mut cpu = cpu.split_off(WARMUP);
    cpu.sort_by(f64::total_cmp);
    Latencies {
        wall,
        cpu,
        queries,
        episodes,
    }
}

fn rusage_cpu_s() -> f64 {
    // SAFETY: getrusage fills the struct we own.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: valid pointer to a rusage.
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(u.ru_utime) + tv(u.ru_stime)
}

fn proc_status_kb(key: &str) -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with(key))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|v| v.parse().ok())
        })
        .unwrap_or(0)
}

/// The real loop on the real clock for `CPU_SECONDS`; returns CPU % of one
/// core and the run's step count.
fn cpu_at_30hz<P: Predictor>(
    predictor: P,
    spec: &lfd_task::ActionSpec,
    file: &lfd_robot::run::BundleFile,
    log: &Path,
) -> (f64, u64) {
    let _ = std::fs::remove_file(log);
    let plant = RmpPlant::new(
        PlantConfig::new(RobotProfile::rmp200(), 4).with_noise(NoiseConfig::level(1.0)),
    )
    .expect("plant");
    let mut bus = PlantBus::with_clock(plant, "sim0", lfd_can::RealtimeClock);
    bus.stop_at = Some(CPU_SECONDS * 1_000_000_000);
    let flag = bus.stop_flag.clone();
    // A goal far away: the episode lasts the whole measurement.
    let cfg = RunConfig::new(
        log.to_path_buf(),
        0,
        Goal {
            x_m: 30.0,
            y_m: 5.0,
            theta_rad: 0.0,
        },
    );
    let s = setup((cfg.goal.x_m, cfg.goal.y_m, cfg.goal.theta_rad), spec);
    let wall = Instant::now();
    let cpu0 = rusage_cpu_s();
    let summary =
        lfd_robot::run::run(&mut bus, s, predictor, file, &cfg, &|| flag.get()).expect("run");
    let cpu = rusage_cpu_s() - cpu0;
    let wall_s = wall.elapsed().as_secs_f64();
    (100.0 * cpu / wall_s, summary.core.steps)
}

fn row(figure: &str, value: String, baseline: String, target: &str) {
    println!("| {figure} | {value} | {baseline} | {target} |");
}

/// Latency only, for the wide-bandwidth bundle (its own process, so the
/// main child's memory figure holds one policy, as `lfd-run` does).
fn child_wide(bundle_path: &Path) {
    let task = Positioning::new();
    let (_, bundle) =
        load_bundle(bundle_path, &task, &RobotProfile::rmp200()).expect("bundle loads");
    let policy = bundle.policy;
    let spec = policy.action_spec().clone();
    let l = closed_loop(|| PolicyPredictor::new(&policy, 1), &spec);
    let mut predict_only: Vec<f64> = l
        .queries
        .iter()
        .skip(WARMUP)
        .take(STEPS)
        .map(|z| {
            let t = Instant::now();
            black_box(policy.predict(z).expect("prediction"));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    predict_only.sort_by(f64::total_cmp);
    let us = |v: &[f64], p: f64| format!("{:.1} us", percentile(v, p));
    println!(
        "| widest grid bandwidth: step p50 / p99 / max, wall ({} episodes) | {} / {} / {} | prediction alone {} / {} | <= 200 us (p99) |",
        l.episodes,
        us(&l.wall, 0.5),
        us(&l.wall, 0.99),
        us(&l.wall, 1.0),
        us(&predict_only, 0.5),
        us(&predict_only, 0.99)
    );
    println!(
        "| widest grid bandwidth: step p50 / p99 / max, thread CPU time | {} / {} / {} | | |",
        us(&l.cpu, 0.5),
        us(&l.cpu, 0.99),
        us(&l.cpu, 1.0),
    );
    println!(
        "wide target met: wall {}, CPU time {}",
        percentile(&l.wall, 0.99) <= 200.0,
        percentile(&l.cpu, 0.99) <= 200.0
    );
}

fn child(bundle_path: &Path) {
    let rss_start_kb = proc_status_kb("VmRSS:");
    let task = Positioning::new();
    let profile = RobotProfile::rmp200();
    let t = Instant::now();
    let (file, bundle) = load_bundle(bundle_path, &task, &profile).expect("bundle loads");
    let load_s = t.elapsed().as_secs_f64();
    let policy = bundle.policy;
    let spec = policy.action_spec().clone();
    let rss_loaded_kb = proc_status_kb("VmRSS:");

    let full_l = closed_loop(|| PolicyPredictor::new(&policy, 1), &spec);
    let core_l = closed_loop(|| Constant, &spec);
    let (full, core_only, episodes) = (&full_l.wall, &core_l.wall, full_l.episodes);
    let mut predict_only: Vec<f64> = full_l
        .queries
        .iter()
        .skip(WARMUP)
        .take(STEPS)
        .map(|z| {
            let t = Instant::now();
            black_box(policy.predict(z).expect("prediction"));
            t.elapsed().as_secs_f64() * 1e6
        })
        .collect();
    predict_only.sort_by(f64::total_cmp);

    let log = out_dir().join("run-step-cpu.mcap");
    let (cpu_policy, steps_policy) =
        cpu_at_30hz(PolicyPredictor::new(&policy, 1), &spec, &file, &log);
    let (cpu_const, steps_const) = cpu_at_30hz(Constant, &spec, &file, &log);
    let _ = std::fs::remove_file(&log);
    let hwm_kb = proc_status_kb("VmHWM:");
    let rss_end_kb = proc_status_kb("VmRSS:");

    println!(
        "\nbundle loaded and verified in {:.1} ms; {} closed-loop steps over {} episodes (after {} warm-up)\n",
        load_s * 1e3,
        full.len(),
        episodes,
        WARMUP
    );
    println!("| figure | lfd-run (15,000-point LWR) | baseline | target |");
    println!("|---|---|---|---|");
    let us = |v: &[f64], p: f64| format!("{:.1} us", percentile(v, p));
    row(
        "step p50",
        us(full, 0.5),
        format!("{} (constant predictor)", us(core_only, 0.5)),
        "",
    );
    row(
        "step p99",
        us(full, 0.99),
        format!("{} (constant predictor)", us(core_only, 0.99)),
        "<= 200 us",
    );
    row(
        "step max",
        us(full, 1.0),
        format!("{} (constant predictor)", us(core_only, 1.0)),
        "",
    );
    row(
        "step p50 / p99 / max, thread CPU time",
        format!(
            "{} / {} / {}",
            us(&full_l.cpu, 0.5),
            us(&full_l.cpu, 0.99),
            us(&full_l.cpu, 1.0)
        ),
        format!(
            "{} / {} / {} (constant predictor)",
            us(&core_l.cpu, 0.5),
            us(&core_l.cpu, 0.99),
            us(&core_l.cpu, 1.0)
        ),
        "",
    );
    row(
        "prediction alone p50 / p99",
        format!("{} / {}", us(&predict_only, 0.5), us(&predict_only, 0.99)),
        "-".into(),
        "",
    );

    row(
        &format!("CPU at 30 Hz, {CPU_SECONDS} s real time (with plant and log)"),
        format!("{cpu_policy:.2} % of a core ({steps_policy} steps)"),
        format!("{cpu_const:.2} % (constant predictor, {steps_const} steps)"),
        "",
    );
    row(
        "peak resident memory (VmHWM)",
        format!("{:.1} MB", hwm_kb as f64 / 1024.0),
        format!(
            "{:.1} MB at start, {:.1} MB with the bundle loaded",
            rss_start_kb as f64 / 1024.0,
            rss_loaded_kb as f64 / 1024.0
        ),
        "<= 30 MB",
    );
    println!("\nresident at the end {:.1} MB", rss_end_kb as f64 / 1024.0);
    let ok = percentile(full, 0.99) <= 200.0 && hwm_kb <= 30 * 1024;
    println!("targets met: {ok}");
}

/// The 15,000 points relabelled into the datasets of a kind: goals
/// `0..100` of [`fit_bundles`]'s demonstrations.
fn kind_policies(task: &dyn Task, demos: &lfd_policy::Dataset) -> Vec<(PolicyKind, Policy)> {
    use lfd_policy::SourceKind;
    use lfd_testkit::bundles::{bc_policy, dwl_policy, fps_policy, lwr_policy, relabel};
    let g = goals(100, 77);
    // FPS: primitives by the goal's side (goals 0-89), feedback on the
    // left primitive from goals 90-99.
    let (mut left, mut right) = (Vec::new(), Vec::new());
    for (i, goal) in g.iter().enumerate().take(90) {
        if goal.1 > 0.0 { &mut left } else { &mut right }.push(i);
    }
    let feedback: Vec<usize> = (90..100).collect();
    // DWL: three interleaved sources (goal index mod 3), overlapping.
    let source = |r: usize| -> Vec<usize> { (0..100).filter(|i| i % 3 == r).collect() };
    vec![
        (PolicyKind::Lwr, lwr_policy(task, "demo", demos.clone())),
        (PolicyKind::Bc, bc_policy(task, demos.clone())),
        (
            PolicyKind::Fps,
            fps_policy(
                task,
                relabel(demos, &left, SourceKind::Demonstration, "left"),
                relabel(demos, &right, SourceKind::Demonstration, "right"),
                relabel(demos, &feedback, SourceKind::Correction, "left"),
            ),
        ),
        (
            PolicyKind::Dwl,
            dwl_policy(
                task,
                [
                    (
                        "demo",
                        relabel(demos, &source(0), SourceKind::Demonstration, "demo"),
                    ),
                    (
                        "feedback_p",
                        relabel(demos, &source(1), SourceKind::PositiveCredit, "feedback_p"),
                    ),
                    (
                        "feedback_c",
                        relabel(demos, &source(2), SourceKind::Correction, "feedback_c"),
                    ),
                ],
            ),
        ),
    ]
}

/// The positioning task with the measured speeds and the sine of the
/// bearing appended: six dimensions, `[goal_distance_sq, goal_bearing,
/// heading_error, current_v, current_omega, sin_bearing]`, so the runtime
/// step is measured at the 15,000 points x 6-D of the policy core's bench.
/// The first five are `Positioning::with_current_action`'s own.
#[derive(Debug, Clone, Copy)]
struct Positioning6 {
    inner: Positioning,
}

impl Positioning6 {
    fn new() -> Self {
        Self {
            inner: Positioning::with_current_action(),
        }
    }

    /// The 6-D points of `demos` (positioning's 3-D demonstrations, each
    /// demonstration's points in order, as `positioning_demonstrations`
    /// writes them): the speeds at a step are the previous step's command
    /// (zero at each demonstration's start), as the synthetic teacher's
    /// unicycle integrates them.
    fn lift(demos: &lfd_policy::Dataset) -> lfd_policy::Dataset {
        let mut out = lfd_policy::Dataset::new(6, demos.action_dim()).expect("dataset");
        let mut prev: Option<(&Option<String>, [f64; 2])> = None;
        for i in 0..demos.len() {
            let m = demos.meta(i);
            let speeds = match prev {
                Some((label, a)) if *label == m.primitive => a,
                _ => [0.0, 0.0],
            };
            let z = demos.observation(i);
            let z6 = [z[0], z[1], z[2], speeds[0], speeds[1], z[1].sin()];
            out.push(m.clone(), &z6, demos.action(i)).expect("point");
            let a = demos.action(i);
            prev = Some((&m.primitive, [a[0], a[1]]));
        }
        out
    }
}

impl Task for Positioning6 {
    fn name(&self) -> &'static str {
        "positioning-6d-bench"
    }
    fn version(&self) -> u32 {
        1
    }
    fn observation_spec(&self) -> lfd_task::ObservationSpec {
        lfd_task::ObservationSpec::from_pairs(&[
            ("goal_distance_sq", "m^2"),
            ("goal_bearing", "rad"),
            ("heading_error", "rad"),
            ("current_v", "m/s"),
            ("current_omega", "rad/s"),
            ("sin_bearing", "1"),
        ])
    }
    fn action_spec(&self) -> lfd_task::ActionSpec {
        self.inner.action_spec()
    }
    fn observation(
        &self,
        state: &lfd_task::RobotState,
        context: &TaskContext,
    ) -> Result<Vec<f64>, lfd_task::Error> {
        let mut z = self.inner.observation(state, context)?;
        z.push(z[1].sin());
        Ok(z)
    }
    fn is_success(
        &self,
        state: &lfd_task::RobotState,
        context: &TaskContext,
    ) -> Result<bool, lfd_task::Error> {
        self.inner.is_success(state, context)
    }
    fn metrics(
        &self,
        trace: &[lfd_task::TraceStep],
        context: &TaskContext,
    ) -> Result<lfd_task::TaskMetrics, lfd_task::Error> {
        self.inner.metrics(trace, context)
    }
}

/// A task, its 15,000 points, and how to make the task for each episode.
type KindCase<'a> = (
    &'a dyn Task,
    &'a lfd_policy::Dataset,
    &'a dyn Fn() -> Box<dyn Task>,
);

/// Step latency per policy kind (lwr, bc, fps, dwl) on the same 15,000
/// points, each through `lfd_control::PolicyPredictor` as `lfd-run` runs
/// it (a dwl policy draws its source at every step): on the positioning
/// task (3-D) and on [`Positioning6`] (6-D).
fn child_kinds() {
    let task3 = Positioning::new();
    let demos3 = positioning_demonstrations(&task3, &goals(100, 77), 150, 3).expect("demos");
    assert_eq!(demos3.len(), 15_000);
    let demos6 = Positioning6::lift(&demos3);
    let make3 = || -> Box<dyn Task> { Box::new(Positioning::new()) };
    let make6 = || -> Box<dyn Task> { Box::new(Positioning6::new()) };
    let cases: [KindCase<'_>; 2] = [
        (&task3, &demos3, &make3),
        (&Positioning6::new(), &demos6, &make6),
    ];
    let mut ok = true;
    for (task, demos, make) in cases {
        let t = Instant::now();
        let policies = kind_policies(task, demos);
        println!(
            "\nper kind, 15,000 points x {}-D, task {} ({} fits took {:.1} s)\n",
            task.obs_dim(),
            task.name(),
            policies.len(),
            t.elapsed().as_secs_f64()
        );
        println!(
            "| kind | sub-policies (points) | step p50 / p99 / max, wall | step p99, thread CPU | prediction alone p50 / p99 | target |"
        );
        println!("|---|---|---|---|---|---|");
        let us = |v: &[f64], p: f64| format!("{:.1} us", percentile(v, p));
        for (kind, policy) in &policies {
            let spec = policy.action_spec().clone();
            let l = closed_loop_on(make, || PolicyPredictor::new(policy, 1), &spec);
            let mut draws = lfd_control::SelectionStream::new(1);
            let mut predict_only: Vec<f64> = l
                .queries
                .iter()
                .skip(WARMUP)
                .take(STEPS)
                .map(|z| {
                    let d = draws.next_draw();
                    let t = Instant::now();
                    black_box(policy.predict_sampled(z, d).expect("prediction"));
                    t.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            predict_only.sort_by(f64::total_cmp);
            let subs: Vec<String> = policy
                .sub_policies()
                .iter()
                .map(|s| format!("{} ({})", s.name(), s.dataset().len()))
                .collect();
            println!(
                "| {kind} | {} | {} / {} / {} | {} | {} / {} | <= 200 us (p99) |",
                subs.join(", "),
                us(&l.wall, 0.5),
                us(&l.wall, 0.99),
                us(&l.wall, 1.0),
                us(&l.cpu, 0.99),
                us(&predict_only, 0.5),
                us(&predict_only, 0.99),
            );
            ok &= percentile(&l.wall, 0.99) <= 200.0;
        }
    }
    println!("\nper-kind target met (wall p99 <= 200 us for every kind and both tasks): {ok}");
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.iter().any(|a| a == "--child-kinds") {
        child_kinds();
        return;
    }
    // `--kinds-only`: just the per-kind table (its own child process).
    if args.iter().any(|a| a == "--kinds-only") {
        let exe = std::env::current_exe().expect("own path");
        let status = std::process::Command::new(&exe)
            .arg("--child-kinds")
            .status()
            .expect("child runs");
        assert!(status.success(), "child --child-kinds failed: {status}");
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--child") {
        child(Path::new(args.get(i + 1).expect("--child BUNDLE")));
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "--child-wide") {
        child_wide(Path::new(args.get(i + 1).expect("--child-wide BUNDLE")));
        return;
    }
    let bundle = out_dir().join("run-step-15k.lfdb");
    let wide = out_dir().join("run-step-15k-wide.lfdb");
    fit_bundles(&bundle, &wide);
    let exe = std::env::current_exe().expect("own path");
    for (flag, path) in [("--child", &bundle), ("--child-wide", &wide)] {
        let status = std::process::Command::new(&exe)
            .arg(flag)
            .arg(path)
            .status()
            .expect("child runs");
        assert!(status.success(), "child {flag} failed: {status}");
    }
    let status = std::process::Command::new(&exe)
        .arg("--child-kinds")
        .status()
        .expect("child runs");
    assert!(status.success(), "child --child-kinds failed: {status}");
}
