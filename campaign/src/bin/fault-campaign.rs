//! The seeded fault campaign.
//!
//! `cargo run -p aircap-campaign --release --bin fault-campaign -- [--seeds N] [--first S]
//!  [--seed S --kind KIND] [--report FILE] [--verbose]`
//!
//! Runs seeds S..S+N (default 0..100; seed s draws fault kind s mod 10), prints and writes
//! the per-fault table, and for every run with a violation the command that replays it.
//! Exit 1 when any invariant was violated.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use aircap_campaign::faults::schedule::draw_kind;
use aircap_campaign::faults::{FaultKind, draw, render_table, run_seed};

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let (mut seeds, mut first, mut one, mut kind, mut report, mut verbose) =
        (100u64, 0u64, None, None, None::<PathBuf>, false);
    while let Some(a) = args.next() {
        let mut val = || args.next().unwrap_or_else(|| panic!("{a} needs a value"));
        match a.as_str() {
            "--seeds" => seeds = val().parse().expect("--seeds N"),
            "--first" => first = val().parse().expect("--first S"),
            "--seed" => one = Some(val().parse::<u64>().expect("--seed S")),
            "--kind" => {
                let v = val();
                kind = Some(FaultKind::from_name(&v).unwrap_or_else(|| panic!("unknown --kind {v}")));
            }
            "--report" => report = Some(PathBuf::from(val())),
            "--verbose" => verbose = true,
            "-h" | "--help" => {
                println!("fault-campaign [--seeds N] [--first S] [--seed S --kind KIND] [--report FILE] [--verbose]");
                println!("kinds: {}", FaultKind::ALL.map(|k| k.name()).join(", "));
                return ExitCode::SUCCESS;
            }
            _ => {
                eprintln!("unknown argument {a} (see --help)");
                return ExitCode::from(2);
            }
        }
    }
    let workspace = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let list: Vec<u64> = match one {
        Some(s) => vec![s],
        None => (first..first + seeds).collect(),
    };
    let t0 = std::time::Instant::now();
    let mut runs = Vec::new();
    for s in list {
        let fault = match kind {
            Some(k) => draw_kind(s, k),
            None => draw(s),
        };
        match run_seed(s, fault, &workspace) {
            Ok(r) => {
                let status = if r.violations.is_empty() {
                    "ok".to_string()
                } else {
                    format!("{} VIOLATIONS", r.violations.len())
                };
                eprintln!(
                    "seed {s:4} {:12} MAV {} {:5.1}–{:5.1} s: {status}, recover {:?} s, min separation {:.2} m",
                    fault.kind.name(),
                    fault.mav_index + 1,
                    fault.start_s,
                    fault.end_s(),
                    r.recover_s.map(|x| (x * 100.0).round() / 100.0),
                    r.min_separation_m
                );
                if verbose {
                    for (i, t, from, to, why) in &r.transitions {
                        eprintln!("    t = {t:.2} s MAV {}: {from:?} → {to:?} ({why})", i + 1);
                    }
                    for v in &r.violations {
                        eprintln!(
                            "    t = {:.2} s {:?}: {} — {}",
                            v.t_s,
                            v.mav_index.map(|i| i + 1),
                            v.invariant,
                            v.detail
                        );
                    }
                }
                if !r.violations.is_empty() {
                    eprintln!("    replay: {}", r.replay_command());
                }
                runs.push(r);
            }
            Err(e) => {
                eprintln!("seed {s}: the run could not start: {e}");
                return ExitCode::from(2);
            }
        }
    }
    let table = render_table(&runs);
    println!("{table}");
    println!("{} runs in {:.1} s wall", runs.len(), t0.elapsed().as_secs_f64());
    if let Some(p) = report {
        let text = format!(
            "# Fault campaign report\n\n`{}`\n\n{table}\n",
            std::env::args().collect::<Vec<_>>().join(" ")
        );
        if let Err(e) = std::fs::write(&p, text) {
            eprintln!("{}: {e}", p.display());
            return ExitCode::from(2);
        }
    }
    if runs.iter().any(|r| !r.violations.is_empty()) {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
