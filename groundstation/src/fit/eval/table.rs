//! Table-1-style text and CSV of per-joint errors for one or more methods.

use aircap_body::joints::SMPL24_NAMES;

use super::metrics::SequenceSummary;

/// One row per joint: e_jp (m) and e_ja (deg) for each named method; then the sequence means.
pub fn text_table(methods: &[(&str, &SequenceSummary)]) -> String {
    let mut s = format!("{:<12}", "joint");
    for (name, _) in methods {
        s += &format!(" | {:>14} {:>9}", format!("{name} e_jp m"), "e_ja deg");
    }
    s.push('\n');
    let nj = methods.first().map(|m| m.1.e_jp_mean_m.len()).unwrap_or(0);
    for j in 0..nj {
        s += &format!("{:<12}", SMPL24_NAMES.get(j).copied().unwrap_or("?"));
        for (_, m) in methods {
            s += &format!(" | {:>14.3} {:>9.1}", m.e_jp_mean_m[j], m.e_ja_mean_deg[j]);
        }
        s.push('\n');
    }
    for (label, f) in [
        (
            "MPJPE m",
            (|m: &SequenceSummary| m.mpjpe_mean_m) as fn(&SequenceSummary) -> f64,
        ),
        ("PA-MPJPE m", |m| m.pa_mpjpe_mean_m),
        ("root mean m", |m| m.root_error_mean_m),
        ("root med m", |m| m.root_error_median_m),
        ("root max m", |m| m.root_error_max_m),
        ("root vert m", |m| m.root_error_vertical_mean_m),
    ] {
        s += &format!("{label:<12}");
        for (_, m) in methods {
            s += &format!(" | {:>14.3} {:>9}", f(m), "");
        }
        s.push('\n');
    }
    s
}

/// CSV: `method,joint,e_jp_m,e_ja_deg` rows, then `method,summary,<metric>,<value>` rows.
pub fn csv_table(methods: &[(&str, &SequenceSummary)]) -> String {
    let mut s = String::from("method,joint,e_jp_m,e_ja_deg\n");
    for (name, m) in methods {
        for j in 0..m.e_jp_mean_m.len() {
            s += &format!(
                "{name},{},{:.5},{:.3}\n",
                SMPL24_NAMES.get(j).copied().unwrap_or("?"),
                m.e_jp_mean_m[j],
                m.e_ja_mean_deg[j]
            );
        }
        for (k, v) in [
            ("mpjpe_m", m.mpjpe_mean_m),
            ("pa_mpjpe_m", m.pa_mpjpe_mean_m),
            ("root_mean_m", m.root_error_mean_m),
            ("root_median_m", m.root_error_median_m),
            ("root_max_m", m.root_error_max_m),
            ("root_vertical_mean_m", m.root_error_vertical_mean_m),
        ] {
            s += &format!("{name},summary,{k},{v:.5}\n");
        }
    }
    s
}
