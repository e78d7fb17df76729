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

/// The soak's image path in little: a fault-free minute with every camera capture recorded as
/// an image at 40 Hz (the field rate) through the recorders' JPEG encoders. Every image must be
/// in the finished files (the run's own check, a violation otherwise), and the files read here
/// hold 40 Hz of them per MAV.
#[test]
fn a_run_recording_images_keeps_every_capture() {
    use aircap_campaign::faults::recording::topic_stamps_ns;
    use aircap_campaign::faults::schedule::draw_kind;
    use aircap_campaign::faults::{RunOptions, run_seed_with};
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = std::env::temp_dir().join(format!("aircap-campaign-images-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let opts = RunOptions {
        end_s: Some(60.0),
        keep_recordings: Some(dir.clone()),
        record_images_hz: Some(40.0),
        ..RunOptions::default()
    };
    let r = run_seed_with(0, draw_kind(0, FaultKind::None), &workspace, &opts, &mut |_, _| {}).unwrap();
    assert!(r.violations.is_empty(), "{:?}", r.violations);
    for mav in 1..=3 {
        let path = dir.join(format!("mav{mav}.mcap"));
        let bytes = std::fs::read(&path).unwrap();
        let images = topic_stamps_ns(&bytes, "/camera/image").unwrap();
        let span_s = (images.last().unwrap() - images[0]) as f64 / 1e9;
        let hz = (images.len() - 1) as f64 / span_s;
        assert!(span_s > 55.0, "{}: images over {span_s} s", path.display());
        assert!(
            (39.0..=41.0).contains(&hz),
            "{}: {} images at {hz} Hz",
            path.display(),
            images.len()
        );
        assert!(
            images.windows(2).all(|w| w[0] < w[1]),
            "{}: images out of order",
            path.display()
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}
