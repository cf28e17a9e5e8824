//! Conversion throughput and memory, end to end, on one core.
//!
//! `cargo bench -p lfd-dataset --bench convert [-- --minutes M]` writes two
//! synthetic demonstration logs the way the recorder does (12 frames per
//! 10 ms status cycle, `/rmp/status` per cycle, teleop at 20 Hz, 60 s
//! episodes): one of M minutes (default 10) and one ten times longer. Each is
//! converted in a child process pinned to one CPU; the parent reads the
//! child's peak resident set size from `wait4`. Printed per log: CAN frames,
//! conversion seconds (inside the child: hashing, reading, assembling,
//! resampling, observation, Parquet writing and rename), frames per second,
//! and peak RSS. The short log's RSS is the baseline of the RSS ratio.
//! A read-only pass over each log (the `lfd-log` reader alone) is measured
//! the same way, as the baseline of both throughput and memory.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use lfd_dataset::synthetic::{SyntheticSpec, write_synthetic_log};
use lfd_dataset::{ConvertOptions, convert};

fn pin_to_one_cpu() {
    // SAFETY: plain libc calls on a zeroed cpu_set_t owned by this frame.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        if libc::sched_getaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &mut set) != 0 {
            return;
        }
        let first = (0..libc::CPU_SETSIZE as usize).find(|&c| libc::CPU_ISSET(c, &set));
        if let Some(cpu) = first {
            let mut one: libc::cpu_set_t = std::mem::zeroed();
            libc::CPU_SET(cpu, &mut one);
            libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &one);
        }
    }
}

fn child(mode: &str, log: &Path, out: &Path) {
    pin_to_one_cpu();
    let t0 = Instant::now();
    let frames = match mode {
        "convert" => {
            let report = convert(&ConvertOptions::new(
                vec![log.to_path_buf()],
                "positioning",
                out,
            ))
            .unwrap_or_else(|e| {
                eprintln!("conversion failed: {e}");
                std::process::exit(1)
            });
            assert!(report.complete && report.rows > 0);
            report.totals.can_frames
        }
        _ => {
            let reader = lfd_log::LogReader::open(log).unwrap_or_else(|e| {
                eprintln!("open failed: {e}");
                std::process::exit(1)
            });
            let mut frames = 0u64;
            for rec in reader {
                match rec {
                    Ok(lfd_log::LogRecord::Can { .. }) => frames += 1,
                    Ok(_) => {}
                    Err(e) => {
                        eprintln!("read failed: {e}");
                        std::process::exit(1)
                    }
                }
            }
            frames
        }
    };
    println!("{frames} {}", t0.elapsed().as_secs_f64());
}

struct Run {
    frames: u64,
    secs: f64,
    max_rss_kib: i64,
}

fn run_child(mode: &str, log: &Path, out: &Path) -> Run {
    let exe = std::env::current_exe().expect("current exe");
    // Reaped below with wait4 (which also gives its rusage), not `wait`.
    #[allow(clippy::zombie_processes)]
    let child = Command::new(exe)
        .args(["--child", mode])
        .arg(log)
        .arg(out)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .expect("spawn child");
    let pid = child.id() as libc::pid_t;
    let mut stdout = child.stdout.expect("stdout");
    let mut status = 0;
    // SAFETY: zeroed rusage filled by wait4 for our own child.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    let mut text = String::new();
    std::io::Read::read_to_string(&mut stdout, &mut text).expect("child output");
    // SAFETY: waiting for the child we spawned, with valid pointers.
    let r = unsafe { libc::wait4(pid, &mut status, 0, &mut usage) };
    assert_eq!(r, pid, "wait4");
    assert!(
        libc::WIFEXITED(status) && libc::WEXITSTATUS(status) == 0,
        "child failed"
    );
    let mut it = text.split_whitespace();
    let frames = it.next().and_then(|s| s.parse().ok()).expect("frames");
    let secs = it.next().and_then(|s| s.parse().ok()).expect("secs");
    Run {
        frames,
        secs,
        max_rss_kib: usage.ru_maxrss,
    }
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    if args.first().map(String::as_str) == Some("--child") {
        child(&args[1], Path::new(&args[2]), Path::new(&args[3]));
        return;
    }
    let minutes: f64 = args
        .iter()
        .position(|a| a == "--minutes")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
        .unwrap_or(10.0);
    let dir: PathBuf =
        std::env::temp_dir().join(format!("lfd-dataset-bench-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("bench dir");
    let mut logs = Vec::new();
    for (name, m) in [("short", minutes), ("long", minutes * 10.0)] {
        let path = dir.join(format!("{name}.mcap"));
        let t0 = Instant::now();
        let spec = SyntheticSpec {
            duration_s: m * 60.0,
            episode_s: 60.0,
            ..SyntheticSpec::default()
        };
        let (frames, _) = write_synthetic_log(&path, &spec).expect("synthetic log");
        let bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
        eprintln!(
            "generated {name}: {m} min, {frames} frames, {:.1} MiB in {:.1} s",
            bytes as f64 / 1048576.0,
            t0.elapsed().as_secs_f64()
        );
        logs.push((name, path));
    }
    println!("lfd-dataset convert bench (one core, child processes, peak RSS from wait4)");
    println!(
        "{:<22} {:>10} {:>9} {:>14} {:>12}",
        "run", "frames", "secs", "frames/s", "peak RSS MiB"
    );
    let mut runs = Vec::new();
    for (name, path) in &logs {
        let out = dir.join(format!("{name}.parquet"));
        let r = run_child("convert", path, &out);
        println!(
            "{:<22} {:>10} {:>9.3} {:>14.0} {:>12.1}",
            format!("convert {name}"),
            r.frames,
            r.secs,
            r.frames as f64 / r.secs,
            r.max_rss_kib as f64 / 1024.0
        );
        runs.push(r);
    }
    let (short, long) = (&runs[0], &runs[1]);
    let mut reads = Vec::new();
    for (name, path) in &logs {
        let r = run_child("read", path, &dir.join("unused"));
        println!(
            "{:<22} {:>10} {:>9.3} {:>14.0} {:>12.1}",
            format!("read only {name}"),
            r.frames,
            r.secs,
            r.frames as f64 / r.secs,
            r.max_rss_kib as f64 / 1024.0
        );
        reads.push(r);
    }
    println!(
        "RSS ratio of the lfd-log reader alone, long/short: {:.3}",
        reads[1].max_rss_kib as f64 / reads[0].max_rss_kib as f64
    );
    let ratio = long.max_rss_kib as f64 / short.max_rss_kib as f64;
    println!("RSS ratio long/short (10x the log): {ratio:.3} (limit 1.5)");
    let rate = long.frames as f64 / long.secs;
    println!("long-log throughput: {rate:.0} frames/s (target >= 1,000,000)");
    if std::env::var_os("LFD_BENCH_KEEP").is_some() {
        eprintln!("kept {}", dir.display());
    } else {
        let _ = std::fs::remove_dir_all(&dir);
    }
}
