//! The fault campaign's smoke run in the normal suite: one seed of every fault kind (seeds
//! 0–10 draw kinds 0–10), invariants at every step (see `aircap_campaign::faults::run`). The
//! full campaign (≥ 100 seeds, the report table) is
//! `cargo run -p aircap-campaign --release --bin fault-campaign -- --seeds 100 --report FILE`.

use std::path::Path;

use aircap_campaign::faults::{FaultKind, draw, render_table, run_seed};

#[test]
fn one_seed_of_every_fault_kind_keeps_every_invariant() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut runs = Vec::new();
    for seed in 0..FaultKind::ALL.len() as u64 {
        let fault = draw(seed);
        assert_eq!(fault.kind, FaultKind::ALL[seed as usize]);
        runs.push(run_seed(seed, fault, &workspace).expect("the run starts"));
    }
    let table = render_table(&runs);
    println!("{table}");
    for r in &runs {
        assert!(r.steps >= 1190, "seed {} ran {} steps", r.seed, r.steps);
        assert!(
            r.violations.is_empty(),
            "seed {} ({}): {:?}\nreplay: {}\n{table}",
            r.seed,
            r.fault.kind.name(),
            r.violations,
            r.replay_command()
        );
    }
    // The fleet flew: the baseline followed with every MAV within the recovery bound.
    assert!(
        runs[0].recover_s.is_some(),
        "the fault-free run never had every MAV following"
    );
}

#[test]
fn the_same_seed_replays_the_same_run() {
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let a = run_seed(13, draw(13), &workspace).unwrap();
    let b = run_seed(13, draw(13), &workspace).unwrap();
    assert_eq!(a, b);
}
