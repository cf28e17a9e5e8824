//! `lfd eval`: a bundle on a seeded test set in the in-process simulator.

use std::path::PathBuf;

use clap::Args;
use lfd_pipeline::eval::{MAX_TEST_GOALS, TestSet, check_world_for, eval_bundle};
use lfd_pipeline::export::read_bundle;
use lfd_pipeline::sim::WorldSettings;

use crate::Exit;

/// Run a policy bundle on a seeded test set in the simulator and report the task's metrics.
#[derive(Debug, Args)]
#[command(
    after_help = "Examples:\n  lfd eval policy.lfdb --test-seed 502\n  lfd eval policy.lfdb --test-seed 502 --goals 25 --json --out eval.json\n\n\
The world is the bundle's task's. Positioning: goals are drawn from the test seed alone (a stream \
no practice set uses) within the positioning study's bounds; each goal is one execution from the \
origin with its own noise seed. Trajectory following: --goals counts runs along the study's \
sinusoid, each with its own noise seed; the report adds precision and point turns. Ball \
interception: --goals counts starts drawn from the test seed (robot and ball uniform on the 5 m \
field, thesis line 646), on the `ball-sim` robot without noise; success is an interception and \
the time is the task's execution time. Racetrack (racetrack-ranges): --track FILE names the track \
file; --goals counts runs from its start, each with its own noise seed, on the `track-sim` robot \
with the thesis's 5 % noise; success is reaching the finish line, with the percent of the track \
completed and the mean speed. Nothing is logged and nothing is learnt: the numbers depend only \
on the bundle, the seed and the world."
)]
pub struct EvalArgs {
    /// The policy bundle (.lfdb).
    #[arg(value_name = "BUNDLE")]
    pub bundle: PathBuf,
    /// Seed of the test goals and their noise.
    #[arg(long, value_name = "N")]
    pub test_seed: u64,
    /// Number of test goals, or of runs for a task without goals (1 to
    /// 10000: each is a simulated execution whose path the report keeps).
    #[arg(long, value_name = "N", default_value_t = 25,
          value_parser = clap::value_parser!(u64).range(1..=MAX_TEST_GOALS as u64))]
    pub goals: u64,
    /// Robot profile of the simulated robot (default: the task's world's,
    /// `ball-sim` for ball interception, else `rmp200`).
    #[arg(long, value_name = "NAME")]
    pub profile: Option<String>,
    /// Plant noise level (0 off; default: the task's world's, 0 for ball
    /// interception, else 1).
    #[arg(long, value_name = "X")]
    pub noise_level: Option<f64>,
    /// The track file a racetrack bundle drives on (`tracks/*.toml`).
    #[arg(long, value_name = "FILE")]
    pub track: Option<PathBuf>,
    /// Threads, 1 to 256 (the result does not depend on it).
    #[arg(long, value_name = "N", default_value_t = 2,
          value_parser = clap::value_parser!(u64).range(1..=256))]
    pub threads: u64,
    /// Also write the full report (per goal, with paths) as JSON here.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Print the report as JSON (without the paths).
    #[arg(long)]
    pub json: bool,
}

/// Runs `lfd eval`.
pub fn run(args: EvalArgs) -> anyhow::Result<Exit> {
    // The world is the bundle's task's.
    let task = read_bundle(&args.bundle)?.policy.task_name().to_owned();
    let defaults = WorldSettings::for_task(&task);
    let world = WorldSettings {
        profile: args.profile.unwrap_or(defaults.profile),
        noise_level: args.noise_level.unwrap_or(defaults.noise_level),
        task,
        track: args.track.map(|p| p.display().to_string()),
    };
    check_world_for(&args.bundle, &world)?;
    let mut test = TestSet::positioning(args.test_seed);
    // Both fit: clap bounds them far below usize::MAX.
    test.goals = usize::try_from(args.goals)?;
    let threads = usize::try_from(args.threads)?;
    let mut report = eval_bundle(&args.bundle, &world, &test, threads, args.out.as_ref())?;
    if args.json {
        for e in &mut report.episodes {
            e.path.clear();
        }
    }
    crate::stdout::print_report(&report, args.json)?;
    Ok(Exit::Success)
}
