//! Hostile input, on stable: every decoder of `vader_tests::decoders` takes its real examples,
//! then a bounded, seeded run of mutations of them (bit flips, interesting integers over length
//! fields, insertions, deletions, truncations, splices of two examples), then every input a fuzz
//! run ever crashed it with (`tests/fuzz-regressions/<decoder>/`). Nothing may panic.
//!
//! `VADER_FUZZ_ITERATIONS` sets the mutations per decoder (default 5,000, which CI runs); the
//! long runs are cargo-fuzz's (`fuzz/`, see the README).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::Path;

use rand::{Rng, RngExt, SeedableRng};
use rand_pcg::Pcg64Mcg;
use vader_tests::decoders::{DECODERS, Decoder};

const DEFAULT_ITERATIONS: usize = 5_000;

/// Values that sit on the edges of length and count fields.
const INTERESTING: [u32; 10] = [
    0,
    1,
    0x7f,
    0x80,
    0xff,
    0x100,
    0x7fff,
    0xffff,
    0x7fff_ffff,
    0xffff_ffff,
];

/// `seed` changed one to four ways, `other` spliced in sometimes.
fn mutate(rng: &mut impl Rng, seed: &[u8], other: &[u8]) -> Vec<u8> {
    let mut data = seed.to_vec();
    for _ in 0..rng.random_range(1..=4) {
        let len = data.len();
        let at = if len == 0 {
            0
        } else {
            rng.random_range(0..len)
        };
        match rng.random_range(0..8) {
            0 if len > 0 => data[at] ^= 1 << rng.random_range(0..8),
            1 if len > 0 => data[at] = rng.random(),
            2 if len >= 4 => {
                let value = INTERESTING[rng.random_range(0..INTERESTING.len())];
                let bytes = if rng.random() {
                    value.to_be_bytes()
                } else {
                    value.to_le_bytes()
                };
                let at = at.min(len - 4);
                let width = [1, 2, 4][rng.random_range(0..3)];
                data[at..at + width].copy_from_slice(&bytes[4 - width..]);
            }
            3 => {
                let n = rng.random_range(1..=16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                data.splice(at..at, bytes);
            }
            4 if len > 0 => {
                let end = (at + rng.random_range(1..=32)).min(len);
                data.drain(at..end);
            }
            5 => data.truncate(at),
            6 if len > 0 => {
                let end = (at + rng.random_range(1..=64)).min(len);
                let copy = data[at..end].to_vec();
                let to = rng.random_range(0..=data.len());
                data.splice(to..to, copy);
            }
            _ if !other.is_empty() => {
                let from = rng.random_range(0..other.len());
                data.truncate(at);
                data.extend_from_slice(&other[from..]);
            }
            _ => {}
        }
    }
    data
}

/// Runs `decoder` on `input`: whether it took it, or the panic's message when it panicked.
fn survives(decoder: &Decoder, input: &[u8]) -> Result<bool, String> {
    catch_unwind(AssertUnwindSafe(|| (decoder.run)(input)))
        .map_err(|payload| vader_core::panic::message(payload.as_ref()))
}

fn regressions(decoder: &Decoder) -> Vec<Vec<u8>> {
    let folder = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz-regressions")
        .join(decoder.name);
    let Ok(entries) = std::fs::read_dir(folder) else {
        return Vec::new();
    };
    entries
        .flatten()
        .map(|e| std::fs::read(e.path()).expect("a regression input reads"))
        .collect()
}

#[test]
fn no_decoder_panics_on_hostile_input() {
    let iterations = std::env::var("VADER_FUZZ_ITERATIONS")
        .ok()
        .and_then(|n| n.parse().ok())
        .unwrap_or(DEFAULT_ITERATIONS);
    // Quiet: each caught panic would print its message and backtrace otherwise.
    let hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut crashes = Vec::new();
    for decoder in &DECODERS {
        let seeds = (decoder.seeds)();
        assert!(!seeds.is_empty(), "{} has no examples", decoder.name);
        let mut rng = Pcg64Mcg::seed_from_u64(0x7a55);
        let mutated = (0..iterations).map(|_| {
            let seed = &seeds[rng.random_range(0..seeds.len())];
            let other = &seeds[rng.random_range(0..seeds.len())];
            mutate(&mut rng, seed, other)
        });
        let inputs: Vec<Vec<u8>> = seeds
            .iter()
            .cloned()
            .chain(regressions(decoder))
            .chain(mutated)
            .collect();
        let mut taken = 0;
        for input in &inputs {
            match survives(decoder, input) {
                Ok(took) => taken += took as usize,
                Err(message) => crashes.push(format!(
                    "{}: {message} on {} bytes: {:02x?}",
                    decoder.name,
                    input.len(),
                    &input[..input.len().min(64)]
                )),
            }
        }
        eprintln!("{}: {} inputs, {taken} taken", decoder.name, inputs.len());
    }
    std::panic::set_hook(hook);
    assert!(crashes.is_empty(), "{}", crashes.join("\n"));
}

#[test]
fn the_examples_are_accepted_as_they_are() {
    // The run above starts from inputs the decoders take, or its mutations would only ever
    // test the first refusal.
    for decoder in &DECODERS {
        for (i, seed) in (decoder.seeds)().iter().enumerate() {
            let taken = survives(decoder, seed).unwrap_or_else(|m| panic!("{}: {m}", decoder.name));
            assert!(taken, "{} refuses its example {i}", decoder.name);
        }
    }
}
