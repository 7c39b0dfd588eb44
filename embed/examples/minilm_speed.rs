//! Time per sentence of all-MiniLM-L6-v2 on this machine, alone and in batches of four:
//! `cargo run --release -p serp-embed --features minilm --example minilm_speed`
//! (needs `scripts/fetch-minilm`). A measurement, not a test: it prints, it asserts nothing.

use serp_embed::{MiniLm, TextEmbedder};
use std::process::ExitCode;
use std::time::Instant;

const SENTENCES: [&str; 4] = [
    "corridor 2.4 m wide; narrowest gap ahead 1.2 m at 3.1 m; speed 0.9 m/s",
    "open space; clutter 0.1 points/m² within 4 m; speed 1.5 m/s",
    "I want to play some sports",
    "find the fire extinguisher in the kitchen",
];
const ROUNDS: usize = 20;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("minilm_speed: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> Result<(), serp_embed::EmbedError> {
    let m = MiniLm::load_default()?;
    m.embed("warm up")?;
    let per_sentence =
        |began: Instant| began.elapsed().as_secs_f64() * 1e3 / (ROUNDS * SENTENCES.len()) as f64;
    let began = Instant::now();
    for _ in 0..ROUNDS {
        for s in SENTENCES {
            m.embed(s)?;
        }
    }
    let alone = per_sentence(began);
    let began = Instant::now();
    for _ in 0..ROUNDS {
        m.embed_batch(&SENTENCES)?;
    }
    let batched = per_sentence(began);
    println!("all-MiniLM-L6-v2: {alone:.1} ms per sentence alone, {batched:.1} ms in batches of 4");
    Ok(())
}
