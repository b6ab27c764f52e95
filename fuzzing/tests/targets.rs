//! Every fuzz target over its seeds (each accepted) and 400 deterministic mutations of each: none may
//! panic. The
//! libFuzzer runs (`fuzz/`, nightly) explore further; this keeps every parser's input space exercised
//! on stable in every test run.

#[test]
fn every_target_returns_on_its_seeds_and_their_mutations() {
    for (name, target, seeds) in echoslam_fuzzing::TARGETS {
        let seeds = seeds();
        assert!(!seeds.is_empty(), "{name}: no seed inputs");
        let mut inputs = 0;
        for (k, seed) in seeds.iter().enumerate() {
            assert!(target(seed), "{name}: seed {k} is refused, so its mutations start from an error");
            for input in echoslam_fuzzing::mutations(seed, 400, k as u64 + 1) {
                target(&input);
                inputs += 1;
            }
        }
        target(&[]);
        eprintln!("{name}: {} seeds, {inputs} mutations", seeds.len());
    }
}
