//! Entry points shared by the fuzz targets (`fuzz/`) and the corpus test
//! (`tests/fuzz_corpus.rs`), so stable `cargo test` runs every committed
//! corpus input through exactly what the fuzzer runs. Each function must
//! never panic, whatever the bytes; where there is an oracle (a round trip,
//! a recovered log that must read back cleanly), it asserts it.

use std::io::Cursor;
use std::path::Path;

use lfd_rmp::{CanFrame, CycleAssembler, RobotProfile, decode};

use crate::reader::Item;
use crate::{LogError, LogReader, format_candump_line, parse_candump_line, recover_stream};

/// Frames from bytes: each 11-byte group is id (2, LE, masked to 11 bits),
/// len (1) and 8 data bytes. Decoded one by one and pushed through a cycle
/// assembler, under both built-in profiles.
pub fn rmp_decode(data: &[u8]) {
    for profile in [RobotProfile::rmp200(), RobotProfile::rmp100()] {
        let mut asm = CycleAssembler::new();
        let mut pushed = 0u64;
        for (i, chunk) in data.chunks_exact(11).enumerate() {
            let id = u16::from_le_bytes([chunk[0], chunk[1]]) & 0x7FF;
            let mut bytes = [0u8; 8];
            bytes.copy_from_slice(&chunk[3..11]);
            // Lengths past 8 exercise the decoder's guards too.
            let frame = CanFrame {
                id,
                len: chunk[2] % 10,
                data: bytes,
            };
            let _ = decode(&frame, &profile);
            let _ = asm.push_frame(i as u64 * 1_000_000, &frame, &profile);
            pushed += 1;
        }
        let _ = asm.finish();
        let s = asm.stats();
        // Every frame is counted somewhere or is part of a cycle.
        assert!(s.unknown_frames + s.short_frames + s.other_frames <= pushed);
    }
}

/// Any bytes as a candump line: never panics, and a parsed line formats
/// and re-parses to the same frame (time at microsecond resolution).
pub fn candump_line(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    for line in text.lines() {
        if let Ok(parsed) = parse_candump_line(line) {
            if parsed.iface.is_empty() {
                continue;
            }
            let again = format_candump_line(parsed.time_ns, &parsed.iface, &parsed.frame);
            let back = parse_candump_line(&again);
            let Ok(back) = back else {
                panic!("formatted line {again:?} does not parse: {back:?}");
            };
            assert_eq!(back.frame, parsed.frame, "{again}");
            assert_eq!(back.iface, parsed.iface);
            assert_eq!(back.time_ns, parsed.time_ns / 1000 * 1000);
        }
    }
}

/// Any bytes as a log: the streaming reader never panics and stops.
pub fn mcap_read(data: &[u8]) {
    let mut reader = LogReader::from_reader(Cursor::new(data), Path::new("<fuzz>"));
    let mut items = 0usize;
    while let Some(item) = reader.next_item() {
        items += 1;
        assert!(items <= data.len() + 16, "reader does not make progress");
        if let Ok(Item::Message { .. } | Item::Record(_)) = item {}
    }
}

/// Any bytes as a damaged log: `recover` never panics, and whatever it
/// writes reads back with no structural error.
pub fn mcap_recover(data: &[u8]) {
    let out = Cursor::new(Vec::new());
    let Ok((report, out)) = recover_stream(
        Cursor::new(data),
        data.len() as u64,
        Path::new("<fuzz-in>"),
        out,
        Path::new("<fuzz-out>"),
    ) else {
        return;
    };
    let bytes = out.into_inner();
    let mut messages = 0u64;
    for item in LogReader::from_reader(Cursor::new(&bytes), Path::new("<fuzz-out>")) {
        match item {
            Ok(_) | Err(LogError::BadMessage { .. }) => messages += 1,
            Err(e) => panic!("recovered log does not read back: {e}"),
        }
    }
    let _ = (messages, report);
}
