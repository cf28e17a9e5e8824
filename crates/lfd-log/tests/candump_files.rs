//! candump import and export: garbage is counted, never fatal; status is
//! decoded; export reproduces the input lines.

mod common;

use common::{TempDir, meta};
use lfd_log::{
    Direction, LogReader, LogRecord, LogWriter, WriterOptions, export_candump, format_candump_line,
    import_candump, info,
};
use lfd_rmp::{CanFrame, put_integrator_i32};

/// One status cycle per 10 ms on `iface`, with the integrated fore/aft
/// displacement advancing 332 counts (1 cm) per cycle, and a 0x413 every
/// other cycle.
fn capture(cycles: u32, iface: &str, t0_us: u64) -> Vec<String> {
    let mut lines = Vec::new();
    for c in 0..cycles {
        let t_ns = (t0_us + u64::from(c) * 10_000) * 1_000;
        let mut disp = [0u8; 8];
        put_integrator_i32(&mut disp[0..4], c as i32 * 332);
        let servo = (c as u16).to_be_bytes();
        let frames = [
            CanFrame::with_data(0x400, [0; 8]),
            CanFrame::with_data(0x401, [0xFF, 0xF9, 0x00, 0x0F, 0xFF, 0xFF, 0x00, 0x09]),
            CanFrame::with_data(0x402, [0, 0x0C, 0xFF, 0xF2, 0, 0x4B, servo[0], servo[1]]),
            CanFrame::with_data(0x403, [0; 8]),
            CanFrame::with_data(0x404, disp),
            CanFrame::with_data(0x405, [0; 8]),
            CanFrame::with_data(0x406, [0, 1, 0, 0, 0x02, 0x7A, 0x01, 0x38]),
            CanFrame::with_data(0x407, [0; 8]),
        ];
        for (k, f) in frames.iter().enumerate() {
            lines.push(format_candump_line(t_ns + k as u64 * 100_000, iface, f));
        }
        if c % 2 == 0 {
            let cmd = CanFrame::with_data(0x413, [0, 164, 0xFF, 0x90, 0, 0, 0, 0]);
            lines.push(format_candump_line(t_ns + 900_000, iface, &cmd));
        }
    }
    lines
}

#[test]
fn import_counts_garbage_and_decodes_status_then_export_round_trips() {
    let dir = TempDir::new("candump");
    let mut good = capture(50, "can0", 1_436_509_052_000_000);
    good.extend(capture(3, "can1", 1_436_509_053_000_000));
    let mut text = String::new();
    let garbage = [
        "this is not a frame",
        "(1436509052.249713) can0 12345678#00",
        "(1436509052.249713) can0 413#R",
        "(1436509052.249713) can0 20000080#0000000000000000",
        "(1436509052.249713) can0 413#0011223344556677889900",
        "(1436509052.249713) can0 41G#00",
        "",
    ];
    for (i, line) in good.iter().enumerate() {
        text.push_str(line);
        text.push('\n');
        if i % 97 == 5 {
            text.push_str(garbage[(i / 97) % garbage.len()]);
            text.push('\n');
        }
    }
    text.push_str(&"x".repeat(10_000));
    text.push('\n');
    text.push_str("\u{FFFD}\u{FFFD}\n");
    let mut bytes = text.into_bytes();
    bytes.extend_from_slice(b"\xff\xfe not utf8\n");
    let input = dir.path("capture.log");
    std::fs::write(&input, &bytes).expect("write");

    let log = dir.path("imported.mcap");
    let report = import_candump(&input, &log, &meta()).expect("import");
    assert_eq!(report.frames, good.len() as u64, "{report}");
    assert_eq!(report.status_records, 53);
    assert_eq!(report.teleop_commands, 25 + 2);
    assert!(report.garbage_lines >= 6, "{report}");
    assert_eq!(report.rejected["too_long_line"], 1);
    assert_eq!(report.rejected["not_utf8"], 1);
    assert!(report.rejected["extended_id"] >= 1);
    assert_eq!(
        report.interfaces,
        vec!["can0".to_string(), "can1".to_string()]
    );
    assert_eq!(report.cycle_stats["can0"].dropped_cycles, 0);
    let g = &report.first_garbage[0];
    assert!(g.line > 0 && !g.reason.is_empty());
    // The first garbage line's number points at the right line of the file.
    let file_line = String::from_utf8_lossy(&bytes)
        .lines()
        .nth(g.line as usize - 1)
        .map(str::to_string)
        .expect("line");
    assert!(
        file_line.starts_with(&g.text[..g.text.len().min(10)]),
        "{file_line} vs {}",
        g.text
    );

    // Status decoded with odometry: 49 steps of 1 cm along x on can0.
    let mut last_x = None;
    let mut status = 0;
    for r in LogReader::open(&log).expect("open") {
        if let Ok(LogRecord::Status { rec, .. }) = r {
            status += 1;
            if rec.iface == 0 {
                assert!(rec.cycle.is_complete());
                let a = rec.cycle.attitude.expect("attitude");
                assert!((a.pitch_rad.to_degrees() + 0.897).abs() < 0.13);
                last_x = Some(rec.odom_pose.x_m);
            }
        }
    }
    assert_eq!(status, 53);
    let x = last_x.expect("status on can0");
    assert!((x - 49.0 * 332.0 / 33215.0).abs() < 1e-9, "x = {x}");
    let i = info(&log).expect("info");
    assert!(i.complete);
    assert_eq!(i.status_cycles["can0"].cycles, 50);

    let exported = dir.path("exported.log");
    let er = export_candump(&log, &exported).expect("export");
    assert_eq!(er.frames, good.len() as u64);
    let out = std::fs::read_to_string(&exported).expect("read");
    let out_lines: Vec<&str> = out.lines().collect();
    // Every line comes back, marked as received (the input had no marker).
    assert_eq!(
        out_lines,
        good.iter().map(|l| format!("{l} R")).collect::<Vec<_>>()
    );
}

#[test]
fn export_names_interfaces_and_covers_both_directions() {
    let dir = TempDir::new("export");
    let log = dir.path("two.mcap");
    let mut w = LogWriter::create(&log, &meta(), WriterOptions::default()).expect("create");
    let a = w.add_interface("vcan0");
    let b = w.add_interface("vcan1");
    let f = CanFrame::new(0x413, &[1, 2]).expect("frame");
    w.write_can(Direction::Tx, b, 3_000_001_999, &f).expect("w");
    w.write_can(Direction::Rx, a, 3_000_002_000, &f).expect("w");
    w.finish().expect("finish");
    let out = dir.path("two.log");
    let r = export_candump(&log, &out).expect("export");
    assert_eq!((r.rx_frames, r.tx_frames), (1, 1));
    assert_eq!(
        std::fs::read_to_string(&out).expect("read"),
        "(0000000003.000001) vcan1 413#0102 T\n(0000000003.000002) vcan0 413#0102 R\n"
    );
    // A truncated log is refused, and no output is left behind.
    let bytes = std::fs::read(&log).expect("read");
    let cut = dir.path("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 40]).expect("write");
    let out2 = dir.path("cut.log");
    let e = export_candump(&cut, &out2)
        .expect_err("must fail")
        .to_string();
    assert!(e.contains("cut.mcap"), "{e}");
    assert!(!out2.exists());
    let left: Vec<_> = std::fs::read_dir(dir.path(""))
        .expect("dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("cut.log"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

#[test]
fn import_of_a_missing_file_names_it() {
    let dir = TempDir::new("import-missing");
    let e = import_candump(&dir.path("nope.log"), &dir.path("o.mcap"), &meta())
        .expect_err("must fail")
        .to_string();
    assert!(e.contains("nope.log"), "{e}");
}

#[test]
fn a_round_trip_keeps_sent_frames_on_can_tx() {
    let dir = TempDir::new("direction");
    let log = dir.path("run.mcap");
    let mut w = LogWriter::create(&log, &meta(), WriterOptions::default()).expect("create");
    let iface = w.add_interface("can0");
    for i in 0..300u64 {
        let f = CanFrame::new(0x400 + (i % 8) as u32, &i.to_be_bytes()).expect("frame");
        let dir = if i % 3 == 0 {
            Direction::Tx
        } else {
            Direction::Rx
        };
        w.write_can(dir, iface, 5_000_000_000 + i * 1_000_000, &f)
            .expect("write");
    }
    w.finish().expect("finish");
    let exported = dir.path("run.log");
    let er = export_candump(&log, &exported).expect("export");
    assert_eq!((er.rx_frames, er.tx_frames), (200, 100));
    let back = dir.path("back.mcap");
    let ir = import_candump(&exported, &back, &meta()).expect("import");
    assert_eq!((ir.frames, ir.tx_frames), (300, 100));
    let frames = |path: &std::path::Path| -> Vec<(Direction, u64, CanFrame)> {
        LogReader::open(path)
            .expect("open")
            .filter_map(|r| match r.expect("reads") {
                LogRecord::Can {
                    dir,
                    time_ns,
                    frame,
                    ..
                } => Some((dir, time_ns, frame)),
                _ => None,
            })
            .collect()
    };
    assert_eq!(frames(&back), frames(&log));
}
