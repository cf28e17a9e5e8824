//! Fuzz target: recover on the bytes as a damaged log; the output must read back cleanly.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_log::fuzzing::mcap_recover(data);
});
