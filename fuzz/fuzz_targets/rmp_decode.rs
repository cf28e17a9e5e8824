//! Fuzz target: lfd_rmp::decode and CycleAssembler on frames made of the bytes.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_log::fuzzing::rmp_decode(data);
});
