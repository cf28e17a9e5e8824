//! Fleet conversion throughput: logs per second on 1 and 2 threads.
//!
//! `cargo bench -p lfd-dataset --bench fleet [-- --logs N --seconds S]`
//! writes N (default 16) synthetic demonstration logs of S seconds (default
//! 60; 12 frames per 10 ms status cycle, teleop at 20 Hz, 20 s episodes, two
//! robot profiles, two days), converts them into a fleet directory
//! partitioned by robot, task and date with `--threads 1` and `--threads 2`
//! (best of three runs each), checks that both directories hold the same
//! bytes, and prints logs per second for each and the ratio.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use lfd_dataset::synthetic::{SyntheticSpec, write_synthetic_log};
use lfd_dataset::{FleetOptions, PartitionKey, Reconcile, convert_fleet};
use lfd_rmp::RobotProfile;

fn arg(name: &str, default: f64) -> f64 {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn tree(dir: &Path, rel: &str, out: &mut BTreeMap<String, Vec<u8>>) {
    let Ok(entries) = std::fs::read_dir(dir.join(rel)) else {
        return;
    };
    for e in entries.flatten() {
        let name = format!("{rel}/{}", e.file_name().to_string_lossy());
        if e.path().is_dir() {
            tree(dir, &name, out);
        } else if let Ok(bytes) = std::fs::read(e.path()) {
            out.insert(name, bytes);
        }
    }
}

fn main() {
    let n = arg("--logs", 16.0) as usize;
    let seconds = arg("--seconds", 60.0);
    let dir = std::env::temp_dir().join(format!("lfd-fleet-bench-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    if let Err(e) = std::fs::create_dir_all(&dir) {
        eprintln!("{}: {e}", dir.display());
        std::process::exit(1);
    }
    let day_ns = 86_400_000_000_000u64;
    let logs: Vec<PathBuf> = (0..n)
        .map(|i| {
            let path = dir.join(format!("log-{i:03}.mcap"));
            let spec = SyntheticSpec {
                duration_s: seconds,
                episode_s: 20.0,
                start_ns: 1_767_225_600_000_000_000
                    + (i as u64 % 2) * day_ns
                    + i as u64 * 60_000_000_000,
                profile: if i % 3 == 0 {
                    RobotProfile::rmp100()
                } else {
                    RobotProfile::rmp200()
                },
                ..SyntheticSpec::default()
            };
            if let Err(e) = write_synthetic_log(&path, &spec) {
                eprintln!("{e}");
                std::process::exit(1);
            }
            path
        })
        .collect();
    let bytes: u64 = logs
        .iter()
        .filter_map(|p| std::fs::metadata(p).ok())
        .map(|m| m.len())
        .sum();
    println!(
        "{n} logs of {seconds} s ({:.1} MB), partitioned by robot, task, date; {} cores",
        bytes as f64 / 1e6,
        std::thread::available_parallelism().map_or(1, usize::from)
    );
    let mut best = Vec::new();
    let mut trees = Vec::new();
    for threads in [1usize, 2] {
        let mut times = Vec::new();
        for run in 0..3 {
            let out = dir.join(format!("fleet-{threads}-{run}"));
            let opts = FleetOptions {
                logs: logs.clone(),
                task: None,
                out_dir: out.clone(),
                partition_by: vec![PartitionKey::Robot, PartitionKey::Task, PartitionKey::Date],
                threads,
                rate_hz: 30.0,
                max_gap_cycles: 10,
                allow_truncated: false,
                reconcile: Reconcile::default(),
            };
            let t0 = Instant::now();
            if let Err(e) = convert_fleet(&opts, &|_| {}) {
                eprintln!("{e}");
                std::process::exit(1);
            }
            times.push(t0.elapsed().as_secs_f64());
            if run == 0 {
                let mut t = BTreeMap::new();
                tree(&out, "", &mut t);
                trees.push(t);
            }
        }
        let t = times.iter().cloned().fold(f64::INFINITY, f64::min);
        println!(
            "threads {threads}: best {t:.3} s of {:?} -> {:.2} logs/s",
            times
                .iter()
                .map(|t| (t * 1000.0).round() / 1000.0)
                .collect::<Vec<_>>(),
            n as f64 / t
        );
        best.push(t);
    }
    let same = trees.windows(2).all(|w| w[0] == w[1]);
    println!(
        "speed-up 2 threads / 1 thread: {:.2}x; outputs byte-identical: {same}",
        best[0] / best[1]
    );
    let _ = std::fs::remove_dir_all(&dir);
    if !same {
        std::process::exit(1);
    }
}
