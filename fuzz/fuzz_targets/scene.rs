//! Fuzz target (a): scene parsing plus validation; the body and its checks are `common::scene`.
#![no_main]

// Each target calls one of the bodies.
#[path = "common.rs"]
#[allow(dead_code)]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::scene(data);
});
