//! cargo-fuzz target: `vader_tests::decoders`' `ply_cloud`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("ply_cloud").run)(data);
});
