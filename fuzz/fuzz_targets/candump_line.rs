//! Fuzz target: parse_candump_line, and format/parse round trips of what parses.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_log::fuzzing::candump_line(data);
});
