//! Fuzz target: the review server's HTTP request parser on the bytes as a connection's input.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_review::fuzzing::request(data);
});
