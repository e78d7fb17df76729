//! Per-stage throughput of the offline job (frames/s) on a recorded session:
//! `AIRCAP_BENCH_SESSION=recordings/demo-… cargo bench -p aircap-groundstation --bench offline_stages`
//! (a session folder from `scripts/demo.sh`). Runs the job twice into temporary folders: the
//! first run computes the keypoints, the second takes them from the cache (a fresh cache folder
//! is used for the first run, so both numbers are always measured).

use std::path::PathBuf;

use aircap_groundstation::offline::{self, FitJob};

fn main() {
    let Some(session) = std::env::var_os("AIRCAP_BENCH_SESSION").map(PathBuf::from) else {
        eprintln!(
            "offline_stages: set AIRCAP_BENCH_SESSION to a session folder (scripts/demo.sh writes recordings/demo-*/)"
        );
        std::process::exit(1);
    };
    let tmp = tempfile::tempdir().expect("a temporary folder");
    for (run, label) in [(0, "cold (keypoints computed)"), (1, "warm (keypoints cached)")] {
        let job = FitJob {
            range: std::env::var("AIRCAP_BENCH_RANGE")
                .ok()
                .and_then(|r| r.parse().ok())
                .unwrap_or_default(),
            cache_dir: Some(tmp.path().join("cache")),
            ..FitJob::new(session.clone(), tmp.path().join(format!("run{run}")))
        };
        match offline::run(&job) {
            Ok(offline::RunOutcome::Done(s)) => {
                println!("== {label}");
                for st in &s.report_data.stages {
                    println!(
                        "{:<10} {:>6} {:<11} {:>8.2} s {:>9.1} /s",
                        st.stage,
                        st.items,
                        st.unit,
                        st.seconds,
                        st.per_s()
                    );
                }
                println!("total {:.2} s", s.report_data.total_s);
            }
            Ok(other) => {
                eprintln!("offline_stages: not a whole run: {other:?}");
                std::process::exit(1);
            }
            Err(e) => {
                eprintln!("offline_stages: {e}");
                std::process::exit(1);
            }
        }
    }
}
