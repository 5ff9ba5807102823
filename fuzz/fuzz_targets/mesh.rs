//! Fuzz target (b): OBJ and STL mesh loading; the body and its checks are `common::mesh`.
#![no_main]

// Each target calls one of the bodies.
#[path = "common.rs"]
#[allow(dead_code)]
mod common;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    common::mesh(data);
});
