//! cargo-fuzz target: `vader_tests::decoders`' `xarm_report`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("xarm_report").run)(data);
});
