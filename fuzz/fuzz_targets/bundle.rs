//! Fuzz target: PolicyBundle readers on the bytes with their checksum appended.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_fuzz::bundle(data);
});
