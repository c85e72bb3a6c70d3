//! Writes every decoder's real examples as a cargo-fuzz seed corpus: `DIR/<decoder>/<n>`.
//!
//! `cargo run -p vader-tests --example fuzz_seeds -- fuzz/corpus`

use vader_tests::decoders::DECODERS;

fn main() -> std::io::Result<()> {
    let root = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "fuzz/corpus".to_string());
    for decoder in &DECODERS {
        let folder = std::path::Path::new(&root).join(decoder.name);
        std::fs::create_dir_all(&folder)?;
        let seeds = (decoder.seeds)();
        for (i, seed) in seeds.iter().enumerate() {
            std::fs::write(folder.join(format!("seed-{i}")), seed)?;
        }
        println!(
            "{}: {} seeds in {}",
            decoder.name,
            seeds.len(),
            folder.display()
        );
    }
    Ok(())
}
