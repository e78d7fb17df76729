//! The fuzzing smoke run of the normal test suite (stable toolchain): every committed corpus
//! input and every crasher found so far (`fuzz/regressions/<target>/`) through the same entry
//! points as the `cargo fuzz` targets, then a seeded, bounded mutation run from the corpus.
//! The long runs are `scripts/fuzz.sh [SECONDS]`.

use std::path::{Path, PathBuf};

use aircap_campaign::inputs::TARGETS;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

fn files(dir: &Path) -> Vec<(PathBuf, Vec<u8>)> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut v: Vec<(PathBuf, Vec<u8>)> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .map(|p| {
            let b = std::fs::read(&p).unwrap();
            (p, b)
        })
        .collect();
    v.sort();
    v
}

/// Replays one input, naming it if the entry point panics.
fn replay(target: &str, f: fn(&[u8]), path: &Path, bytes: &[u8]) {
    if std::panic::catch_unwind(|| f(bytes)).is_err() {
        panic!(
            "{target} fails on {} — reproduce: cd fuzz && cargo +nightly fuzz run {target} {}",
            path.display(),
            path.display()
        );
    }
}

#[test]
fn every_corpus_input_and_crasher_replays_cleanly() {
    for (name, f) in TARGETS {
        let corpus = files(&fuzz_dir().join("corpus").join(name));
        // The seeds are committed: an empty corpus would make this test vacuous.
        assert!(
            corpus.len() >= 2,
            "fuzz/corpus/{name} has {} inputs; regenerate with `cargo run -p aircap-campaign --example seed_corpus`",
            corpus.len()
        );
        let regressions = files(&fuzz_dir().join("regressions").join(name));
        println!(
            "{name}: {} corpus inputs, {} regressions",
            corpus.len(),
            regressions.len()
        );
        for (p, b) in corpus.iter().chain(&regressions) {
            replay(name, f, p, b);
        }
    }
}

/// Bit flips, byte overwrites with boundary values, truncation, duplication and splices of the
/// corpus: a bounded, seeded fuzzer for the normal suite (the same seed, the same inputs).
fn mutate(rng: &mut ChaCha8Rng, a: &[u8], b: &[u8]) -> Vec<u8> {
    let mut v = a.to_vec();
    for _ in 0..rng.random_range(1..6) {
        if v.is_empty() {
            v.push(rng.random());
            continue;
        }
        let i = rng.random_range(0..v.len());
        match rng.random_range(0..6) {
            0 => v[i] ^= 1 << rng.random_range(0..8),
            1 => v[i] = [0u8, 0x7f, 0x80, 0xff, b'\n', b'"'][rng.random_range(0..6)],
            2 => v.truncate(i),
            3 => {
                let j = rng.random_range(i..v.len());
                let dup = v[i..j].to_vec();
                v.splice(j..j, dup);
            }
            4 if !b.is_empty() => {
                let j = rng.random_range(0..b.len());
                let k = rng.random_range(j..b.len().min(j + 64) + 1);
                v.splice(i..i, b[j..k].iter().copied());
            }
            _ => v[i] = rng.random(),
        }
    }
    v
}

#[test]
fn seeded_mutations_of_the_corpus_never_break_a_property() {
    const PER_TARGET: usize = 300;
    for (name, f) in TARGETS {
        let corpus = files(&fuzz_dir().join("corpus").join(name));
        assert!(!corpus.is_empty(), "fuzz/corpus/{name} is empty");
        let mut rng = ChaCha8Rng::seed_from_u64(16);
        for k in 0..PER_TARGET {
            let a = &corpus[rng.random_range(0..corpus.len())].1;
            let b = &corpus[rng.random_range(0..corpus.len())].1;
            let input = mutate(&mut rng, a, b);
            if std::panic::catch_unwind(|| f(&input)).is_err() {
                let out = std::env::temp_dir().join(format!("aircap-fuzz-{name}-{k}"));
                std::fs::write(&out, &input).unwrap();
                panic!(
                    "{name}: mutation {k} breaks a property; input saved to {} — add it to fuzz/regressions/{name}/",
                    out.display()
                );
            }
        }
    }
}

/// Defects the fuzzers found that are not fixed yet (their owners are named in
/// `aircap_campaign::inputs::KNOWN_DEFECTS` and fuzz/known-defects/README.md). The fuzz targets
/// filter them so that fuzzing looks past them; this test keeps the list true: each input must
/// still break its unfiltered entry point. When one is fixed this test fails — move the input
/// to fuzz/regressions/<target>/ (and drop the filter) so it guards the fix from then on.
#[test]
fn known_defects_are_listed_and_still_reproduce() {
    use aircap_campaign::inputs::KNOWN_DEFECTS;
    for (name, f, where_) in KNOWN_DEFECTS {
        let inputs = files(&fuzz_dir().join("known-defects").join(name));
        assert!(
            !inputs.is_empty(),
            "fuzz/known-defects/{name} has no input for: {where_}"
        );
        for (p, b) in inputs {
            let b2 = b.clone();
            let still_broken = std::panic::catch_unwind(move || f(&b2)).is_err();
            assert!(
                still_broken,
                "{} no longer fails ({where_} is fixed?): move it to fuzz/regressions/{name}/",
                p.display()
            );
            // The filtered target (what the fuzzers and the regressions run) survives it.
            let filtered = TARGETS.iter().find(|t| t.0 == name).expect("a target of that name").1;
            replay(name, filtered, &p, &b);
        }
    }
}
