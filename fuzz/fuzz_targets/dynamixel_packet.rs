//! cargo-fuzz target: `vader_tests::decoders`' `dynamixel_packet`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("dynamixel_packet").run)(data);
});
