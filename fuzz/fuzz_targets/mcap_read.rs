//! Fuzz target: the streaming LogReader on the bytes as a log.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_log::fuzzing::mcap_read(data);
});
