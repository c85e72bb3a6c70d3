//! cargo-fuzz target: `vader_tests::decoders`' `rig_file`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("rig_file").run)(data);
});
