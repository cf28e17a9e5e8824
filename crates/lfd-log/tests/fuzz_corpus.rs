//! Runs every file of the fuzz corpus (`fuzz/corpus/<target>/`) through the
//! fuzz targets' entry points, so stable CI exercises them without nightly.
//! `LFD_REGEN_CORPUS=1` rewrites the seed files from the generator below
//! (the fuzzer's own additions are left alone).

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::{Path, PathBuf};

use lfd_log::{
    Direction, EpisodeEvent, EpisodeEventKind, EpisodeKind, LogMetadata, LogWriter, StatusRecord,
    TeleopCommand, WriterOptions, fuzzing, recover_stream,
};
use lfd_rmp::{CanFrame, Pose2, RobotProfile, StatusCycle, put_integrator_i32};

type Target = (&'static str, fn(&[u8]));

const TARGETS: [Target; 4] = [
    ("rmp_decode", fuzzing::rmp_decode),
    ("candump_line", fuzzing::candump_line),
    ("mcap_read", fuzzing::mcap_read),
    ("mcap_recover", fuzzing::mcap_recover),
];

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target)
}

/// Frames in the rmp_decode target's format: id (2, LE), len, 8 data bytes.
fn rmp_bytes(frames: &[(u16, u8, [u8; 8])]) -> Vec<u8> {
    let mut out = Vec::new();
    for (id, len, data) in frames {
        out.extend(id.to_le_bytes());
        out.push(*len);
        out.extend(data);
    }
    out
}

/// A small log with every record type, deterministic (fixed metadata).
fn small_log(compression: bool) -> Vec<u8> {
    let meta = LogMetadata {
        robot_model: "rmp200".into(),
        profile: RobotProfile::rmp200(),
        software_version: "corpus".into(),
        git_hash: "corpus".into(),
        extra: BTreeMap::new(),
    };
    let opts = WriterOptions {
        compression,
        chunk_size_bytes: 512,
        ..WriterOptions::default()
    };
    let mut w = LogWriter::from_writer(Cursor::new(Vec::new()), Path::new("seed"), &meta, opts)
        .expect("writer");
    let iface = w.add_interface("can0");
    let t0 = 1_436_509_052_000_000_000u64;
    for i in 0..40u64 {
        let mut data = [0u8; 8];
        put_integrator_i32(&mut data[0..4], i as i32 * 100);
        let f = CanFrame::with_data(0x400 + (i % 8) as u16, data);
        w.write_can(Direction::Rx, iface, t0 + i * 1_000_000, &f)
            .expect("w");
        w.tick(t0 + i * 1_000_000).expect("tick");
    }
    w.write_can(
        Direction::Tx,
        iface,
        t0,
        &CanFrame::with_data(0x413, [0; 8]),
    )
    .expect("w");
    w.write_status(
        t0,
        &StatusRecord {
            iface,
            cycle: StatusCycle::default(),
            odom_pose: Pose2::default(),
        },
    )
    .expect("w");
    w.write_teleop(
        t0,
        &TeleopCommand {
            velocity_mps: 0.1,
            turn_radps: 0.0,
            velocity_counts: 33,
            turn_counts: 0,
            source: "bus:0x413".into(),
        },
    )
    .expect("w");
    w.write_episode(
        t0,
        &EpisodeEvent {
            event: EpisodeEventKind::Start,
            episode_id: 1,
            kind: EpisodeKind::Demonstration,
            task: "t".into(),
            goal: None,
            teacher: None,
            primitive: None,
            reason: None,
        },
    )
    .expect("w");
    w.write_json("/events", "e", "{}", t0, &serde_json::json!({"k": 1}))
        .expect("w");
    w.attach("a.txt", "text/plain", t0, b"attached").expect("w");
    w.finish_into_inner().expect("finish").into_inner()
}

/// `log` with the length of its `n`th chunk set by `damage`.
fn with_chunk_length(log: &[u8], n: usize, damage: impl Fn(u64) -> u64) -> Vec<u8> {
    let mut out = log.to_vec();
    let mut pos = 8usize;
    let mut seen = 0;
    while pos + 9 <= out.len() {
        let len = u64::from_le_bytes(out[pos + 1..pos + 9].try_into().expect("8"));
        if out[pos] == 0x06 {
            if seen == n {
                out[pos + 1..pos + 9].copy_from_slice(&damage(len).to_le_bytes());
                return out;
            }
            seen += 1;
        }
        pos += 9 + len as usize;
    }
    panic!("the seed log has fewer than {} chunks", n + 1);
}

/// A small log with lz4 chunks (mcap's own writer), on our CAN channel.
fn lz4_log() -> Vec<u8> {
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Lz4))
        .chunk_size(Some(256))
        .create(Cursor::new(Vec::new()))
        .expect("writer");
    let schema = w
        .add_schema(lfd_log::CAN_SCHEMA_NAME, lfd_log::CAN_ENCODING, b"")
        .expect("schema");
    let rx = w
        .add_channel(schema, "/can/rx", lfd_log::CAN_ENCODING, &BTreeMap::new())
        .expect("channel");
    for i in 0..30u32 {
        let f = CanFrame::with_data(0x400 + (i % 8) as u16, [i as u8; 8]);
        let header = mcap::records::MessageHeader {
            channel_id: rx,
            sequence: i,
            log_time: u64::from(i) * 1_000_000,
            publish_time: u64::from(i) * 1_000_000,
        };
        w.write_to_known_channel(&header, &lfd_log::encode_can_record(0, &f))
            .expect("message");
    }
    w.finish().expect("finish");
    w.into_inner().into_inner()
}

fn seeds() -> Vec<(&'static str, String, Vec<u8>)> {
    let mut s: Vec<(&'static str, String, Vec<u8>)> = Vec::new();
    let vectors = [
        (
            0x401u16,
            8u8,
            [0xFF, 0xF9, 0x00, 0x0F, 0xFF, 0xFF, 0x00, 0x09],
        ),
        (0x402, 8, [0x00, 0x0C, 0xFF, 0xF2, 0x00, 0x4B, 0x18, 0xD4]),
        (0x403, 8, [0xFE, 0x06, 0xFF, 0xFF, 0x00, 0x4F, 0x00, 0x00]),
        (0x404, 8, [0xFC, 0x19, 0xFF, 0xFF, 0xFF, 0xAC, 0xFF, 0xFF]),
        (0x405, 8, [0xFF, 0xF9, 0x00, 0xA7, 0x00, 0x80, 0x00, 0x00]),
        (0x406, 8, [0x00, 0x01, 0x00, 0x00, 0x02, 0x7A, 0x01, 0x38]),
    ];
    s.push(("rmp_decode", "protocol-vectors".into(), rmp_bytes(&vectors)));
    let mut cycle = vec![(0x400u16, 8u8, [0u8; 8])];
    cycle.extend(vectors);
    cycle.push((0x680, 8, [0, 0, 0, 0x80, 0, 0, 0, 0]));
    cycle.push((0x407, 8, [0; 8]));
    cycle.push((0x413, 8, [0, 1, 0, 2, 0, 50, 0, 15]));
    cycle.push((0x402, 3, [1; 8]));
    cycle.push((0x414, 8, [0; 8]));
    s.push((
        "rmp_decode",
        "cycle-and-odd-frames".into(),
        rmp_bytes(&cycle),
    ));

    let lines = [
        (
            "good",
            "(1436509052.249713) can0 413#0001020304050607\n(1.5) vcan1 7FF#\n(2.0) can0 400#11.22.33 T\n",
        ),
        (
            "bad",
            "garbage\n(1.0) can0 12345678#00\n(1.0) can0 413#R\n(1.0) can0 20000080#0000000000000000\n(1.0) can0 413##1aa\n(1.0) can0 413#0G\n(1.0) can0 413#000102030405060708\n",
        ),
        (
            "edge",
            "(99999999999.999999999) c 1#00_F\n(0.0) x 0#\n()\n(.) a b\n",
        ),
    ];
    for (name, text) in lines {
        s.push(("candump_line", name.into(), text.as_bytes().to_vec()));
    }

    let zstd_log = small_log(true);
    let plain_log = small_log(false);
    for target in ["mcap_read", "mcap_recover"] {
        s.push((target, "log-zstd".into(), zstd_log.clone()));
        s.push((target, "log-plain".into(), plain_log.clone()));
        s.push((
            target,
            "log-truncated".into(),
            zstd_log[..zstd_log.len() * 2 / 3].to_vec(),
        ));
        let mut damaged = plain_log.clone();
        let mid = damaged.len() / 2;
        damaged[mid] ^= 0xFF;
        s.push((target, "log-damaged".into(), damaged));
        s.push((target, "magic-only".into(), mcap::MAGIC.to_vec()));
        s.push((
            target,
            "log-flipped-chunk-length".into(),
            with_chunk_length(&zstd_log, 1, |l| l ^ 0x10),
        ));
        s.push((
            target,
            "log-placeholder-chunk-length".into(),
            with_chunk_length(&zstd_log, 1, |_| u64::MAX),
        ));
        s.push((target, "log-lz4".into(), lz4_log()));
    }
    s
}

#[test]
fn every_corpus_file_runs_through_its_target() {
    if std::env::var_os("LFD_REGEN_CORPUS").is_some() {
        for (target, name, bytes) in seeds() {
            let dir = corpus_dir(target);
            std::fs::create_dir_all(&dir).expect("create corpus dir");
            std::fs::write(dir.join(format!("seed-{name}")), bytes).expect("write seed");
        }
    }
    for (target, run) in TARGETS {
        let dir = corpus_dir(target);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| {
                panic!(
                    "{}: {e} (LFD_REGEN_CORPUS=1 makes the seeds)",
                    dir.display()
                )
            })
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "{}: empty corpus", dir.display());
        for f in &files {
            let bytes = std::fs::read(f).expect("read corpus file");
            let result = std::panic::catch_unwind(|| run(&bytes));
            assert!(result.is_ok(), "{target} panicked on {}", f.display());
        }
        eprintln!("{target}: {} corpus files ok", files.len());
    }
}

#[test]
fn seeds_exercise_what_they_claim() {
    // The seed logs are valid, and recovery of the truncated one keeps data.
    let log = small_log(true);
    let (report, _) = recover_stream(
        Cursor::new(&log[..log.len() * 2 / 3]),
        (log.len() * 2 / 3) as u64,
        Path::new("seed"),
        Cursor::new(Vec::new()),
        Path::new("out"),
    )
    .expect("recover");
    assert!(report.messages_total > 0, "{report}");
    // A broken chunk length costs that chunk only: recovery resumes after it.
    let damaged = with_chunk_length(&log, 1, |_| u64::MAX);
    let (report, _) = recover_stream(
        Cursor::new(&damaged),
        damaged.len() as u64,
        Path::new("seed"),
        Cursor::new(Vec::new()),
        Path::new("out"),
    )
    .expect("recover");
    assert_eq!(report.chunks_lost, 0, "{report}");
    assert_eq!(report.lost_spans.len(), 1, "{report}");
    assert!(report.chunks_recovered > 1, "{report}");
    // The lz4 seed reads whole.
    let lz4 = lz4_log();
    let n = lfd_log::LogReader::from_reader(Cursor::new(&lz4), Path::new("lz4"))
        .inspect(|r| assert!(r.is_ok(), "lz4 seed: {r:?}"))
        .count();
    assert_eq!(n, 30);
    let n = lfd_log::LogReader::from_reader(Cursor::new(&log), Path::new("seed"))
        .inspect(|r| assert!(r.is_ok(), "clean seed: {r:?}"))
        .count();
    assert!(n > 40);
}
