//! cargo-fuzz target: `vader_tests::decoders`' `frame_stream`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("frame_stream").run)(data);
});
