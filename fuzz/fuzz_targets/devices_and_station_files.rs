//! cargo-fuzz target: `vader_tests::decoders`' `devices_and_station_files`.
#![no_main]

libfuzzer_sys::fuzz_target!(init: vader_tests::decoders::panics_as_in_production(), |data: &[u8]| {
    (vader_tests::decoders::decoder("devices_and_station_files").run)(data);
});
