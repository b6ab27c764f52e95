//! Writes every fuzz target's seed inputs to `DIR/TARGET/seed-N`, a starting corpus for libFuzzer:
//! `cargo run -p echoslam-fuzzing --example write_seeds -- fuzz/corpus`.

fn main() -> std::io::Result<()> {
    let dir = std::path::PathBuf::from(std::env::args().nth(1).unwrap_or_else(|| "fuzz/corpus".into()));
    for (name, _, seeds) in echoslam_fuzzing::TARGETS {
        let target_dir = dir.join(name);
        std::fs::create_dir_all(&target_dir)?;
        for (k, seed) in seeds().iter().enumerate() {
            std::fs::write(target_dir.join(format!("seed-{k}")), seed)?;
        }
    }
    Ok(())
}
