//! The seeded fault campaign.
//!
//! `cargo run -p aircap-campaign --release --bin fault-campaign -- [--seeds N] [--first S]
//!  [--seed S --kind KIND] [--report FILE] [--verbose]`
//!
//! Runs seeds S..S+N (default 0..100; seed s draws fault kind s mod 11), prints and writes
//! the per-fault table, and for every run with a violation the command that replays it.
//! Exit 1 when any invariant was violated.
//!
//! Soak: `--soak-s 3600 [--first S] [--keep DIR] [--battery-mah C] [--images-hz HZ]` flies
//! seed S without a fault for that long (simulated), recording every state and every camera
//! capture as an image (40 Hz by default; `--images-hz 0`: states only), and prints the
//! process's resident memory every simulated minute; exit 1 on a violation (a state or an image
//! missing from the files among them).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use aircap_campaign::faults::schedule::draw_kind;
use aircap_campaign::faults::{FaultKind, draw, render_table, run_seed};

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let (mut seeds, mut first, mut one, mut kind, mut report, mut verbose) =
        (100u64, 0u64, None, None, None::<PathBuf>, false);
    let (mut soak_s, mut keep, mut battery_mah) = (None::<f64>, None::<PathBuf>, None::<f64>);
    let mut images_hz: f64 = 40.0;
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
            "--soak-s" => soak_s = Some(val().parse().expect("--soak-s SECONDS")),
            "--keep" => keep = Some(PathBuf::from(val())),
            "--battery-mah" => battery_mah = Some(val().parse().expect("--battery-mah MAH")),
            "--images-hz" => {
                images_hz = val().parse().expect("--images-hz HZ");
                if !(images_hz.is_finite() && (0.0..=200.0).contains(&images_hz)) {
                    eprintln!("--images-hz must be in [0, 200], got {images_hz}");
                    return ExitCode::from(2);
                }
            }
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
    if let Some(s) = soak_s {
        let images = (images_hz > 0.0).then_some(images_hz);
        return soak(first, s, keep, battery_mah, images, &workspace);
    }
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

/// Resident memory of this process (kB), from /proc/self/status.
fn rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn soak(
    seed: u64,
    seconds: f64,
    keep: Option<PathBuf>,
    battery_mah: Option<f64>,
    images_hz: Option<f64>,
    workspace: &Path,
) -> ExitCode {
    use aircap_campaign::faults::{RunOptions, run_seed_with};
    let opts = RunOptions {
        end_s: Some(seconds),
        keep_recordings: keep.clone(),
        battery_capacity_mah: battery_mah,
        record_images_hz: images_hz,
    };
    let t0 = std::time::Instant::now();
    let mut samples: Vec<(f64, u64)> = Vec::new();
    println!("simulated min | RSS MiB | states recorded per MAV");
    let result = run_seed_with(
        seed,
        draw_kind(seed, FaultKind::None),
        workspace,
        &opts,
        &mut |t, counts| {
            let rss = rss_kb().unwrap_or(0);
            samples.push((t, rss));
            println!("{:>13.0} | {:>7.1} | {counts:?}", t / 60.0, rss as f64 / 1024.0);
        },
    );
    let r = match result {
        Ok(r) => r,
        Err(e) => {
            eprintln!("soak did not start: {e}");
            return ExitCode::from(2);
        }
    };
    let wall = t0.elapsed().as_secs_f64();
    // Growth after warm-up: the median of the last ten minutes against the median of minutes 5–15.
    let median = |xs: &mut Vec<u64>| {
        xs.sort_unstable();
        xs.get(xs.len() / 2).copied().unwrap_or(0)
    };
    let mut early: Vec<u64> = samples
        .iter()
        .filter(|(t, _)| (300.0..=900.0).contains(t))
        .map(|s| s.1)
        .collect();
    let mut late: Vec<u64> = samples
        .iter()
        .filter(|(t, _)| *t >= seconds - 600.0)
        .map(|s| s.1)
        .collect();
    let max = samples.iter().map(|s| s.1).max().unwrap_or(0);
    println!(
        "{seconds:.0} s simulated in {wall:.1} s wall ({:.0}× real time); RSS median min 5–15 {:.1} MiB, last 10 min {:.1} MiB, max {:.1} MiB; states or images missing from the files: {}; final states {:?}",
        seconds / wall,
        median(&mut early) as f64 / 1024.0,
        median(&mut late) as f64 / 1024.0,
        max as f64 / 1024.0,
        r.violations
            .iter()
            .filter(|v| v.invariant.contains("recorded")
                || v.invariant.contains("crash")
                || v.invariant.contains("image"))
            .count(),
        r.transitions
            .iter()
            .rev()
            .take(6)
            .map(|(i, t, _, to, _)| (i + 1, (*t as i64), *to))
            .collect::<Vec<_>>(),
    );
    let mut per_mav = std::collections::BTreeMap::<usize, (usize, usize)>::new();
    for (i, _, _, to, _) in &r.transitions {
        let e = per_mav.entry(i + 1).or_default();
        e.0 += 1;
        if *to == aircap_protocol::MissionState::Searching {
            e.1 += 1;
        }
    }
    println!("mission transitions per MAV (all, to Searching): {per_mav:?}");
    if std::env::var_os("SOAK_TRANSITIONS").is_some() {
        for (i, t, from, to, why) in &r.transitions {
            println!("  t = {t:.2} s MAV {}: {from:?} → {to:?} ({why})", i + 1);
        }
    }
    if let Some(k) = &keep {
        println!(
            "recordings kept in {} (read them: python3 scripts/read_mcap.py {}/*.mcap)",
            k.display(),
            k.display()
        );
    }
    for v in &r.violations {
        eprintln!(
            "violation t = {:.2} s {:?}: {} — {}",
            v.t_s,
            v.mav_index.map(|i| i + 1),
            v.invariant,
            v.detail
        );
    }
    if r.violations.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(1)
    }
}
