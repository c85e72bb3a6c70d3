//! cargo-fuzz target: `vader_tests::decoders`' `mcap_session`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("mcap_session").run)(data);
});
