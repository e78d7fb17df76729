//! The campaign's table: per fault kind, runs, runs with a violation, violations by
//! invariant, and time to recover (median / worst).

use std::collections::BTreeMap;

use super::run::RunResult;
use super::schedule::FaultKind;

#[derive(Debug, Default)]
pub struct Report {
    pub runs: Vec<RunResult>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Markdown table (one row per fault kind) and, below it, every violation with its replay
/// command.
pub fn render_table(runs: &[RunResult]) -> String {
    let mut by_kind: BTreeMap<FaultKind, Vec<&RunResult>> = BTreeMap::new();
    for r in runs {
        by_kind.entry(r.fault.kind).or_default().push(r);
    }
    let mut out = String::new();
    out += "| fault | runs | runs with violations | violations (by invariant) | recover median s | recover worst s | min separation m |\n";
    out += "|---|---:|---:|---|---:|---:|---:|\n";
    for (kind, rs) in &by_kind {
        let bad = rs.iter().filter(|r| !r.violations.is_empty()).count();
        let mut inv: BTreeMap<&str, usize> = BTreeMap::new();
        for r in rs {
            for v in &r.violations {
                *inv.entry(v.invariant).or_default() += 1;
            }
        }
        let inv_text = if inv.is_empty() {
            "0".to_string()
        } else {
            inv.iter()
                .map(|(k, n)| format!("{k}: {n}"))
                .collect::<Vec<_>>()
                .join(", ")
        };
        let mut rec: Vec<f64> = rs.iter().filter_map(|r| r.recover_s).collect();
        let worst = rec.iter().copied().fold(f64::NAN, f64::max);
        let unrecovered = rs.iter().filter(|r| r.recover_s.is_none()).count();
        let med = median(&mut rec);
        let min_sep = rs.iter().map(|r| r.min_separation_m).fold(f64::INFINITY, f64::min);
        let fmt = |x: Option<f64>| {
            x.filter(|v| v.is_finite())
                .map(|v| format!("{v:.2}"))
                .unwrap_or("-".into())
        };
        out += &format!(
            "| {} | {} | {} | {} | {}{} | {} | {} |\n",
            kind.name(),
            rs.len(),
            bad,
            inv_text,
            fmt(med),
            if unrecovered > 0 {
                format!(" ({unrecovered} never)")
            } else {
                String::new()
            },
            fmt(Some(worst)),
            fmt(Some(min_sep)),
        );
    }
    let failing: Vec<&RunResult> = runs.iter().filter(|r| !r.violations.is_empty()).collect();
    if !failing.is_empty() {
        out += "\nViolations (first 3 per run):\n\n";
        for r in failing {
            out += &format!(
                "* seed {} ({}, MAV {}, {:.1}–{:.1} s): replay `{}`\n",
                r.seed,
                r.fault.kind.name(),
                r.fault.mav_index + 1,
                r.fault.start_s,
                r.fault.end_s(),
                r.replay_command()
            );
            for v in r.violations.iter().take(3) {
                out += &format!(
                    "  * t = {:.2} s{}: {} — {}\n",
                    v.t_s,
                    v.mav_index.map(|i| format!(" MAV {}", i + 1)).unwrap_or_default(),
                    v.invariant,
                    v.detail
                );
            }
        }
    }
    out
}
