//! Recorder throughput on real SocketCAN: `lfd-record` records `vcan0` while
//! this program sends numbered frames at several paced rates and flat out.
//! For each rate: the rate actually achieved by the sender, frames logged,
//! kernel drops counted by the recorder (checked against the truth: logged +
//! dropped = sent), and the recorder's CPU time per second and per 1,000
//! frames/s.
//!
//! Run where vcan0 exists, with release binaries:
//!     cargo build --release -p lfd-robot -p lfd-system-tests --bins
//!     tests/vcan/run.sh -- target/release/vcan-record-bench
//! Output: a Markdown table on stdout.

use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::{Context, Result, bail};
use lfd_log::{Direction, LogReader, LogRecord};
use lfd_rmp::CanFrame;
use lfd_system_tests::{read_json, scratch, signal, start_recorder, vcan0, wait_timeout};

/// User + system CPU seconds of a process, from /proc.
fn cpu_s(pid: u32) -> Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat"))?;
    // Fields after the parenthesised command name; utime and stime are 14, 15.
    let rest = stat.rsplit_once(')').context("stat format")?.1;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f[11].parse::<f64>()? + f[12].parse::<f64>()?;
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) } as f64;
    Ok(ticks / hz)
}

/// Sends `n` frames at `rate` (in 1 ms batches so pacing survives a slow
/// clock), or flat out; returns (sent, achieved rate).
fn send(iface: &str, n: u32, rate: Option<f64>) -> Result<(u32, f64)> {
    let sock = lfd_can::CanSocket::open(iface)?;
    let t0 = lfd_can::now_realtime_ns();
    let start = Instant::now();
    let mut sent = 0u32;
    let mut seq = 0u32;
    while seq < n {
        let batch_end = match rate {
            Some(r) => {
                let due = ((start.elapsed().as_secs_f64() + 0.001) * r) as u32;
                due.clamp(seq + 1, n)
            }
            None => n,
        };
        while seq < batch_end {
            let mut data = [0u8; 8];
            data[..4].copy_from_slice(&seq.to_be_bytes());
            if sock.send(&CanFrame::with_data(0x123, data)).is_ok() {
                sent += 1;
            }
            seq += 1;
        }
        if rate.is_some() {
            lfd_can::sleep_until_ns(t0 + start.elapsed().as_nanos() as u64 + 1_000_000);
        }
    }
    Ok((sent, f64::from(sent) / start.elapsed().as_secs_f64()))
}

fn logged(path: &Path) -> Result<u64> {
    let mut n = 0;
    for rec in LogReader::open(path)? {
        if let LogRecord::Can {
            dir: Direction::Rx,
            frame,
            ..
        } = rec?
        {
            n += u64::from(frame.id == 0x123);
        }
    }
    Ok(n)
}

fn main() -> Result<()> {
    let iface = vcan0();
    let dir = scratch("record-bench");
    println!(
        "| target rate (frames/s) | achieved | sent | logged | kernel drops | recorder CPU % | CPU % per 1,000 frames/s |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (i, rate) in [
        Some(1_000.0),
        Some(4_000.0),
        Some(8_000.0),
        Some(16_000.0),
        None,
    ]
    .into_iter()
    .enumerate()
    {
        let n = rate.map_or(200_000, |r| (r * 4.0) as u32);
        let log = dir.join(format!("bench-{i}.mcap"));
        let summary = dir.join(format!("bench-{i}.json"));
        let mut rec = start_recorder(
            &dir,
            &log,
            &[
                "--iface",
                &iface,
                "--kind",
                "demonstration",
                "--task",
                "positioning",
                "--quiet",
                "--summary-out",
                summary.to_str().context("path")?,
            ],
        )?;
        std::thread::sleep(Duration::from_millis(300));
        let cpu0 = cpu_s(rec.id())?;
        let wall0 = Instant::now();
        let (sent, achieved) = send(&iface, n, rate)?;
        let busy_s = wall0.elapsed().as_secs_f64();
        let cpu_busy = cpu_s(rec.id())? - cpu0;
        std::thread::sleep(Duration::from_secs(1));
        lfd_can::CanSocket::open(&iface)?.send(&CanFrame::with_data(0x124, [0; 8]))?;
        std::thread::sleep(Duration::from_millis(500));
        signal(&rec, libc::SIGTERM);
        if !wait_timeout(&mut rec, "lfd-record", Duration::from_secs(120))?.success() {
            bail!("recorder failed, see {}", dir.display());
        }
        let drops = read_json(&summary)?["stats"]["kernel_drops_total"]
            .as_u64()
            .unwrap_or(0);
        let got = logged(&log)?;
        let cpu_pct = cpu_busy / busy_s * 100.0;
        let target = rate.map_or("flat out".to_string(), |r| format!("{r:.0}"));
        println!(
            "| {target} | {achieved:.0} | {sent} | {got} | {drops}{} | {cpu_pct:.1} | {:.2} |",
            if got + drops == u64::from(sent) {
                ""
            } else {
                " (MISMATCH)"
            },
            cpu_pct / (achieved / 1000.0)
        );
        let _ = std::fs::remove_file(&log);
    }
    println!(
        "\nmode: {}",
        std::env::var("LFD_VCAN_MODE").unwrap_or_else(|_| "?".into())
    );
    Ok(())
}
