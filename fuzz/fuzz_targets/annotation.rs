//! Fuzz target: AnnotationFile::parse, and the canonical form's round trip.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_fuzz::annotation(data);
});
