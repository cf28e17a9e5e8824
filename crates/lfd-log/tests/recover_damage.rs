//! `recover` on damaged framing and hostile sizes: a corrupt chunk length
//! (one flipped bit, u64::MAX) costs that chunk only and the report names
//! the exact byte range skipped; a chunk declaring more than the memory
//! budget is reported and skipped, with the peak memory of the recovering
//! process bounded (measured in a child process, from its own VmHWM).

mod common;

use std::io::Write;
use std::path::Path;

use common::{TempDir, meta, numbered_frame, read_frames};
use lfd_log::{Direction, LogWriter, RECOVER_BUFFER_LIMIT_BYTES, WriterOptions, recover};

const T0: u64 = 1_700_000_000_000_000_000;

/// A finished log of 10 s at 500 Hz: about 10 chunks.
fn chunked_log(path: &Path) -> u32 {
    let mut w = LogWriter::create(path, &meta(), WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    let n = 5_000u32;
    for i in 0..n {
        let t = T0 + u64::from(i) * 2_000_000;
        w.write_can(Direction::Rx, iface, t, &numbered_frame(i))
            .expect("write");
        w.tick(t).expect("tick");
    }
    w.finish().expect("finish");
    n
}

/// (offset, body length) of every top-level chunk.
fn chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
    let mut pos = 8usize;
    let mut out = Vec::new();
    while pos + 9 <= bytes.len() {
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().expect("8")) as usize;
        if bytes[pos] == 0x06 {
            out.push((pos, len));
        }
        if bytes[pos] == 0x0F {
            break;
        }
        pos += 9 + len;
    }
    out
}

/// Damages the length of chunk 3 with `damage`, recovers, and checks that
/// exactly that chunk's bytes were skipped and every other frame kept.
fn check_resync(name: &str, damage: impl Fn(u64) -> u64) {
    let dir = TempDir::new(name);
    let path = dir.path("run.mcap");
    let total = chunked_log(&path);
    let mut bytes = std::fs::read(&path).expect("read");
    let list = chunks(&bytes);
    assert!(list.len() >= 9, "{} chunks", list.len());
    let (at, len) = list[3];
    let old = u64::from_le_bytes(bytes[at + 1..at + 9].try_into().expect("8"));
    bytes[at + 1..at + 9].copy_from_slice(&damage(old).to_le_bytes());
    let bad = dir.path("bad.mcap");
    std::fs::write(&bad, &bytes).expect("write");

    let out = dir.path("fixed.mcap");
    let report = recover(&bad, &out).expect("recover");
    let text = report.to_string();
    assert!(report.input_was_finished, "{text}");
    assert_eq!(report.chunks_recovered as usize, list.len() - 1, "{text}");
    assert_eq!(report.lost_spans.len(), 1, "{text}");
    let span = &report.lost_spans[0];
    // Exactly the damaged chunk: from its opcode to the record after it.
    assert_eq!(span.offset, at as u64, "{text}");
    assert_eq!(span.bytes, 9 + len as u64, "{text}");
    assert_eq!(report.bytes_lost, span.bytes, "{text}");
    assert!(
        text.contains(&format!("skipped bytes {}..{}", at, at + 9 + len)),
        "{text}"
    );
    assert!(
        text.contains("reading resumed at the next valid record"),
        "{text}"
    );
    assert!(!text.contains("never reached the file"), "{text}");
    let (frames, errors) = read_frames(&out);
    assert_eq!(errors, 0);
    let lost = total as usize - frames.len();
    assert!(
        lost > 0 && lost < 1_000,
        "lost {lost} frames of one chunk: {text}"
    );
    assert!(frames.iter().any(|f| f.0 == total - 1), "the tail survives");
    assert!(frames.windows(2).all(|w| w[0].0 < w[1].0));
}

#[test]
fn a_flipped_bit_in_a_chunk_length_costs_that_chunk_only() {
    // A low bit: the length still fits in the file but disagrees with the
    // chunk's own header.
    check_resync("flip-low", |len| len ^ (1 << 4));
    // A high bit: the length runs past the end of the file.
    check_resync("flip-high", |len| len ^ (1 << 40));
}

#[test]
fn a_placeholder_length_mid_file_is_not_called_the_unfinished_tail() {
    check_resync("u64-max", |_| u64::MAX);
}

/// An 8 KB log holding one zstd chunk that declares (and holds) 250 MiB of
/// zeros.
fn zero_bomb(path: &Path) {
    let size: u64 = 250 << 20;
    let mut enc = zstd::stream::Encoder::new(Vec::new(), 19).expect("encoder");
    let mut crc = crc32fast::Hasher::new();
    let block = vec![0u8; 1 << 20];
    for _ in 0..(size >> 20) {
        enc.write_all(&block).expect("compress");
        crc.update(&block);
    }
    let data = enc.finish().expect("finish");
    let mut body = Vec::new();
    body.extend(0u64.to_le_bytes()); // message start time
    body.extend(0u64.to_le_bytes()); // message end time
    body.extend(size.to_le_bytes());
    body.extend(crc.finalize().to_le_bytes());
    body.extend(4u32.to_le_bytes());
    body.extend(b"zstd");
    body.extend((data.len() as u64).to_le_bytes());
    body.extend(&data);
    let mut file = mcap::MAGIC.to_vec();
    // Header record: profile "lfd", library "test".
    let mut header = Vec::new();
    for s in ["lfd", "test"] {
        header.extend((s.len() as u32).to_le_bytes());
        header.extend(s.as_bytes());
    }
    file.push(0x01);
    file.extend((header.len() as u64).to_le_bytes());
    file.extend(header);
    file.push(0x06);
    file.extend((body.len() as u64).to_le_bytes());
    file.extend(body);
    std::fs::write(path, file).expect("write");
}

/// The child side of the memory test: recovers the file named by
/// `LFD_RECOVER_CHILD_IN` and prints the report.
#[test]
#[ignore = "run by a_chunk_over_the_budget_is_skipped_in_bounded_memory"]
fn recover_child() {
    let (Ok(input), Ok(output)) = (
        std::env::var("LFD_RECOVER_CHILD_IN"),
        std::env::var("LFD_RECOVER_CHILD_OUT"),
    ) else {
        return;
    };
    let report = recover(Path::new(&input), Path::new(&output)).expect("recover");
    println!("{report}");
    // The peak resident memory of this process, as the kernel counted it.
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status");
    let peak = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .expect("VmHWM");
    println!("{peak}");
}

#[test]
fn a_chunk_over_the_budget_is_skipped_in_bounded_memory() {
    let dir = TempDir::new("bomb");
    let bomb = dir.path("bomb.mcap");
    zero_bomb(&bomb);
    let file_bytes = std::fs::metadata(&bomb).expect("stat").len();
    assert!(file_bytes < 16 * 1024, "{file_bytes} bytes");

    // In process: the report says what was skipped and why.
    let report = recover(&bomb, &dir.path("out.mcap")).expect("recover");
    let text = report.to_string();
    assert_eq!(report.chunks_lost, 1, "{text}");
    assert_eq!(report.chunks_recovered, 0, "{text}");
    assert!(text.contains("memory budget"), "{text}");
    assert!(text.contains(&(250u64 << 20).to_string()), "{text}");

    // In a child: its peak memory stays far below the declared size.
    let exe = std::env::current_exe().expect("test binary");
    let out = std::process::Command::new(exe)
        .args(["recover_child", "--exact", "--ignored", "--nocapture"])
        .env("LFD_RECOVER_CHILD_IN", &bomb)
        .env("LFD_RECOVER_CHILD_OUT", dir.path("child.mcap"))
        .output()
        .expect("run child");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let peak_kib: u64 = stdout
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .expect("the child reports its peak memory");
    let peak_mib = peak_kib / 1024;
    println!("recover of a 250 MiB zstd zero chunk: child peak RSS {peak_mib} MiB");
    assert!(
        peak_mib < (RECOVER_BUFFER_LIMIT_BYTES >> 20) as u64 * 2 + 64,
        "peak RSS {peak_mib} MiB"
    );
}
