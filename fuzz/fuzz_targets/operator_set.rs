//! Fuzz target: OperatorSet::parse against every task's action spec, then every operator applied.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    lfd_fuzz::operator_set(data);
});
