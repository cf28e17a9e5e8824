//! Fuzz target: Track::parse, then the parsed track's geometry.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_fuzz::track_file(data);
});
