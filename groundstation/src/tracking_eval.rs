//! Online tracking evaluation against simulator ground truth (pure): pairs each MAV's
//! `PersonEstimate` with the person's true position at the estimate's own time.

use std::collections::BTreeMap;

use aircap_protocol::{MavId, PersonEstimate, PersonTruth, Timestamp, TrackStatus};

/// Truth samples further than this from an estimate's stamp are not interpolated across.
const MAX_TRUTH_GAP_S: f64 = 0.25;

/// Error statistics of one MAV's estimates.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingStats {
    pub mav: MavId,
    pub samples: usize,
    /// Horizontal (east-north) error, metres.
    pub horizontal_median_m: f64,
    pub horizontal_p95_m: f64,
    pub horizontal_max_m: f64,
    /// 3D error, metres.
    pub error_3d_median_m: f64,
    /// Fraction of estimates that were `Tracking` (not coasting or searching).
    pub tracking_fraction: f64,
    /// The worst horizontal error of an estimate reported as `Tracking` (what the MAVs
    /// follow): a stale estimate called Tracking shows here. `None` when none was.
    pub tracking_horizontal_max_m: Option<f64>,
    /// Median age of the newest data in the estimate (stamp − last update): the pipeline's
    /// latency as the filter sees it.
    pub data_age_median_s: f64,
}

/// One estimate next to the truth at its time (for a CSV of the run).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackingRow {
    pub mav: MavId,
    pub stamp: Timestamp,
    pub status: TrackStatus,
    pub estimate_enu_m: [f64; 3],
    pub truth_enu_m: [f64; 3],
    pub data_age_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Sample {
    stamp: Timestamp,
    position_enu_m: [f64; 3],
    status: TrackStatus,
    last_update: Timestamp,
}

#[derive(Debug, Default)]
pub struct TrackingEvaluator {
    /// Pelvis position by stamp (ns).
    truth: BTreeMap<i64, [f64; 3]>,
    /// (stamp, estimate) per MAV, kept until truth covers them.
    estimates: BTreeMap<MavId, Vec<Sample>>,
    /// Estimates before this time are ignored (filter convergence).
    ignore_before: Option<Timestamp>,
    /// True vehicle positions per MAV (stamp, ENU), for the formation geometry.
    vehicles: BTreeMap<MavId, Vec<(Timestamp, [f64; 3])>>,
}

/// The formation's geometry against truth: where the MAVs flew relative to the person.
#[derive(Debug, Clone, PartialEq)]
pub struct FormationStats {
    /// Per MAV: median horizontal distance to the person, median height above the person's
    /// pelvis, samples.
    pub per_mav: Vec<(MavId, f64, f64, usize)>,
    /// Smallest distance between any two MAVs at the same time (3D), metres.
    pub min_separation_m: f64,
    /// Median over time of the smallest angular gap between neighbours around the person
    /// (360°/N when evenly spaced), degrees.
    pub min_gap_median_deg: f64,
}

impl TrackingEvaluator {
    pub fn new(ignore_before: Option<Timestamp>) -> Self {
        TrackingEvaluator {
            ignore_before,
            ..Default::default()
        }
    }

    pub fn add_vehicle_truth(&mut self, v: &aircap_protocol::VehicleTruth) {
        if self.ignore_before.is_some_and(|t| v.stamp < t) {
            return;
        }
        self.vehicles
            .entry(v.mav)
            .or_default()
            .push((v.stamp, v.position_enu_m));
    }

    /// The formation geometry over the vehicle truth that person truth covers; `None` with
    /// fewer than one MAV sample.
    pub fn formation_stats(&self) -> Option<FormationStats> {
        let mut per_mav = vec![];
        // Samples bucketed to 0.1 s so the MAVs' positions compare at one time.
        let mut by_time: BTreeMap<i64, BTreeMap<MavId, [f64; 3]>> = BTreeMap::new();
        let mut person_at: BTreeMap<i64, [f64; 3]> = BTreeMap::new();
        for (&mav, list) in &self.vehicles {
            let (mut dist, mut up) = (vec![], vec![]);
            for (t, p) in list {
                let Some(q) = self.truth_at(*t) else { continue };
                dist.push(((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt());
                up.push(p[2] - q[2]);
                let bucket = t.as_nanos() / 100_000_000;
                by_time.entry(bucket).or_default().insert(mav, *p);
                person_at.entry(bucket).or_insert(q);
            }
            if !dist.is_empty() {
                let n = dist.len();
                per_mav.push((mav, quantile(&mut dist, 0.5), quantile(&mut up, 0.5), n));
            }
        }
        if per_mav.is_empty() {
            return None;
        }
        let mut min_separation_m = f64::INFINITY;
        let mut min_gaps = vec![];
        for (bucket, at) in &by_time {
            let ps: Vec<[f64; 3]> = at.values().copied().collect();
            for (i, a) in ps.iter().enumerate() {
                for b in &ps[i + 1..] {
                    min_separation_m =
                        min_separation_m.min(((0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>()).sqrt());
                }
            }
            if ps.len() >= 2
                && let Some(q) = person_at.get(bucket)
            {
                let mut angles: Vec<f64> = ps
                    .iter()
                    .map(|p| (p[1] - q[1]).atan2(p[0] - q[0]).to_degrees())
                    .collect();
                angles.sort_by(f64::total_cmp);
                let wrap = angles[0] + 360.0 - angles[angles.len() - 1];
                let gap = angles.windows(2).map(|w| w[1] - w[0]).fold(wrap, f64::min);
                min_gaps.push(gap);
            }
        }
        let min_gap_median_deg = if min_gaps.is_empty() {
            f64::NAN
        } else {
            quantile(&mut min_gaps, 0.5)
        };
        Some(FormationStats {
            per_mav,
            min_separation_m,
            min_gap_median_deg,
        })
    }

    pub fn add_truth(&mut self, t: &PersonTruth) {
        self.truth.insert(t.stamp.as_nanos(), t.root_position_enu_m);
    }

    pub fn add_estimate(&mut self, e: &PersonEstimate) {
        if self.ignore_before.is_some_and(|t| e.stamp < t) || e.status == TrackStatus::Searching {
            return;
        }
        self.estimates.entry(e.producer).or_default().push(Sample {
            stamp: e.stamp,
            position_enu_m: e.position_enu_m,
            status: e.status,
            last_update: e.last_update,
        });
    }

    /// True pelvis position at `t`, linearly interpolated between neighbouring samples.
    pub fn truth_at(&self, t: Timestamp) -> Option<[f64; 3]> {
        let ns = t.as_nanos();
        let before = self.truth.range(..=ns).next_back();
        let after = self.truth.range(ns..).next();
        match (before, after) {
            (Some((&t0, p0)), Some((&t1, p1))) => {
                if (t1 - t0) as f64 * 1e-9 > 2.0 * MAX_TRUTH_GAP_S {
                    return None;
                }
                if t1 == t0 {
                    return Some(*p0);
                }
                let a = (ns - t0) as f64 / (t1 - t0) as f64;
                Some([0, 1, 2].map(|i| p0[i] + a * (p1[i] - p0[i])))
            }
            _ => None,
        }
    }

    /// Every estimate that truth covers, with the truth at its time, in MAV then time order.
    pub fn rows(&self) -> Vec<TrackingRow> {
        let mut out = vec![];
        for (&mav, list) in &self.estimates {
            for e in list {
                let Some(truth) = self.truth_at(e.stamp) else { continue };
                out.push(TrackingRow {
                    mav,
                    stamp: e.stamp,
                    status: e.status,
                    estimate_enu_m: e.position_enu_m,
                    truth_enu_m: truth,
                    data_age_s: e.stamp.seconds_since(e.last_update),
                });
            }
        }
        out
    }

    /// Statistics per MAV, over the estimates that truth covers.
    pub fn stats(&self) -> Vec<TrackingStats> {
        let rows = self.rows();
        let mut out = vec![];
        for &mav in self.estimates.keys() {
            let mine: Vec<&TrackingRow> = rows.iter().filter(|r| r.mav == mav).collect();
            if mine.is_empty() {
                continue;
            }
            let mut h = vec![];
            let mut d3 = vec![];
            let mut age = vec![];
            let mut tracking = 0usize;
            let mut tracking_max: Option<f64> = None;
            for r in &mine {
                let (p, truth) = (r.estimate_enu_m, r.truth_enu_m);
                let (dx, dy, dz) = (p[0] - truth[0], p[1] - truth[1], p[2] - truth[2]);
                let e_h = (dx * dx + dy * dy).sqrt();
                if r.status == TrackStatus::Tracking {
                    tracking_max = Some(tracking_max.map_or(e_h, |m: f64| m.max(e_h)));
                }
                h.push(e_h);
                d3.push((dx * dx + dy * dy + dz * dz).sqrt());
                age.push(r.data_age_s);
                tracking += usize::from(r.status == TrackStatus::Tracking);
            }
            let n = h.len();
            out.push(TrackingStats {
                mav,
                samples: n,
                horizontal_median_m: quantile(&mut h, 0.5),
                horizontal_p95_m: quantile(&mut h, 0.95),
                horizontal_max_m: quantile(&mut h, 1.0),
                error_3d_median_m: quantile(&mut d3, 0.5),
                tracking_fraction: tracking as f64 / n as f64,
                tracking_horizontal_max_m: tracking_max,
                data_age_median_s: quantile(&mut age, 0.5),
            });
        }
        out
    }
}

/// A plain-text summary of the formation geometry.
pub fn format_formation(f: &FormationStats) -> String {
    let mut s = String::from("MAV    distance to person  height above pelvis\n");
    for (mav, d, up, _) in &f.per_mav {
        s += &format!("{:<6} {:>16.2} m  {:>17.2} m\n", mav.to_string(), d, up);
    }
    s += &format!(
        "closest MAV pair {:.2} m; smallest angular gap around the person, median {:.0}°\n",
        f.min_separation_m, f.min_gap_median_deg
    );
    s
}

/// The rows as CSV: `mav,t_s,status,est_e_m,est_n_m,est_u_m,truth_e_m,truth_n_m,truth_u_m,data_age_s`.
pub fn format_csv(rows: &[TrackingRow]) -> String {
    let mut s = String::from("mav,t_s,status,est_e_m,est_n_m,est_u_m,truth_e_m,truth_n_m,truth_u_m,data_age_s\n");
    for r in rows {
        let (e, t) = (r.estimate_enu_m, r.truth_enu_m);
        s += &format!(
            "{},{:.3},{:?},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}\n",
            r.mav.0,
            r.stamp.as_nanos() as f64 * 1e-9,
            r.status,
            e[0],
            e[1],
            e[2],
            t[0],
            t[1],
            t[2],
            r.data_age_s
        );
    }
    s
}

/// Nearest-rank quantile (sorts in place).
fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i]
}

/// A plain-text table of the statistics.
pub fn format_table(stats: &[TrackingStats]) -> String {
    let mut s = String::from(
        "MAV    samples  tracking  horiz median  horiz p95  horiz max  3D median  data age  max while Tracking\n",
    );
    for t in stats {
        let tracking_max = t
            .tracking_horizontal_max_m
            .map_or_else(|| "–".to_string(), |m| format!("{m:.2} m"));
        s += &format!(
            "{:<6} {:>7}  {:>7.0}%  {:>10.2} m  {:>7.2} m  {:>7.2} m  {:>7.2} m  {:>6.2} s  {:>18}\n",
            t.mav.to_string(),
            t.samples,
            100.0 * t.tracking_fraction,
            t.horizontal_median_m,
            t.horizontal_p95_m,
            t.horizontal_max_m,
            t.error_3d_median_m,
            t.data_age_median_s,
            tracking_max
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use aircap_protocol::frames::Quat;

    fn truth(t_s: f64, x: f64) -> PersonTruth {
        PersonTruth {
            stamp: Timestamp::from_secs_f64(t_s),
            root_position_enu_m: [x, 0.0, 1.0],
            root_orientation: Quat::IDENTITY,
            pose_axis_angle: vec![],
            joints_enu_m: vec![],
            shape: vec![],
        }
    }

    fn est(mav: u16, t_s: f64, x: f64, y: f64, status: TrackStatus) -> PersonEstimate {
        PersonEstimate {
            producer: MavId(mav),
            stamp: Timestamp::from_secs_f64(t_s),
            status,
            position_enu_m: [x, y, 1.0],
            velocity_enu_mps: [0.0; 3],
            covariance: [[0.0; 6]; 6],
            self_offset_enu_m: [0.0; 3],
            last_update: Timestamp::from_secs_f64(t_s),
        }
    }

    #[test]
    fn errors_are_measured_against_interpolated_truth() {
        let mut ev = TrackingEvaluator::new(Some(Timestamp::from_secs_f64(1.0)));
        for i in 0..=100 {
            let t = i as f64 * 0.1;
            ev.add_truth(&truth(t, t)); // walking east at 1 m/s
        }
        // MAV 1: exact in x, 0.3 m off in y; MAV 2: 1 m behind.
        for i in 0..50 {
            let t = 0.05 + i as f64 * 0.2;
            ev.add_estimate(&est(1, t, t, 0.3, TrackStatus::Tracking));
            ev.add_estimate(&est(2, t, t - 1.0, 0.0, TrackStatus::Coasting));
        }
        ev.add_estimate(&est(3, 5.0, 0.0, 0.0, TrackStatus::Searching));
        ev.add_estimate(&est(3, 50.0, 0.0, 0.0, TrackStatus::Tracking)); // no truth there
        let s = ev.stats();
        assert_eq!(s.len(), 2, "MAV 3 has nothing evaluable");
        assert!((s[0].horizontal_median_m - 0.3).abs() < 1e-9);
        assert!((s[0].tracking_fraction - 1.0).abs() < 1e-12);
        assert!((s[1].horizontal_max_m - 1.0).abs() < 1e-9);
        assert_eq!(s[1].tracking_fraction, 0.0);
        assert!((s[0].tracking_horizontal_max_m.unwrap() - 0.3).abs() < 1e-9);
        assert_eq!(s[1].tracking_horizontal_max_m, None, "MAV 2 only coasted");
        // Estimates before 1 s are ignored.
        assert_eq!(s[0].samples, 45);
        assert!(format_table(&s).contains("mav2"));
        assert!(s[0].data_age_median_s.abs() < 1e-9);
        let rows = ev.rows();
        assert_eq!(rows.len(), 90);
        let csv = format_csv(&rows);
        assert_eq!(csv.lines().count(), 91);
        assert!(
            csv.lines()
                .nth(1)
                .is_some_and(|l| l.starts_with("1,") && l.contains(",Tracking,"))
        );
    }

    #[test]
    fn formation_geometry_against_truth() {
        let mut ev = TrackingEvaluator::new(None);
        // Samples every 50 ms: two per MAV in a time bucket must not count as a close pair.
        for i in 0..=100 {
            let t = i as f64 * 0.05;
            ev.add_truth(&truth(t, t));
            // Three MAVs 8 m from the walking person, 120° apart, 7 m above the pelvis.
            for (k, deg) in [(1u16, 0.0f64), (2, 120.0), (3, 240.0)] {
                let a = deg.to_radians();
                ev.add_vehicle_truth(&aircap_protocol::VehicleTruth {
                    mav: MavId(k),
                    stamp: Timestamp::from_secs_f64(t),
                    position_enu_m: [t + 8.0 * a.cos(), 8.0 * a.sin(), 8.0],
                    velocity_enu_mps: [1.0, 0.0, 0.0],
                    attitude: aircap_protocol::frames::Quat::IDENTITY,
                });
            }
        }
        let f = ev.formation_stats().unwrap();
        assert_eq!(f.per_mav.len(), 3);
        for (_, d, up, n) in &f.per_mav {
            assert!((d - 8.0).abs() < 1e-9 && (up - 7.0).abs() < 1e-9 && *n == 101);
        }
        // Within a 0.1 s bucket the person and the MAVs are sampled up to 50 ms apart.
        assert!((f.min_gap_median_deg - 120.0).abs() < 1.0, "{}", f.min_gap_median_deg);
        assert!(
            (f.min_separation_m - 8.0 * 3f64.sqrt()).abs() < 0.1,
            "{}",
            f.min_separation_m
        );
        assert!(format_formation(&f).contains("mav3"));
        assert!(TrackingEvaluator::new(None).formation_stats().is_none());
    }

    #[test]
    fn no_truth_no_interpolation_across_gaps() {
        let mut ev = TrackingEvaluator::new(None);
        ev.add_truth(&truth(0.0, 0.0));
        ev.add_truth(&truth(5.0, 5.0));
        assert_eq!(ev.truth_at(Timestamp::from_secs_f64(2.0)), None);
        assert_eq!(ev.truth_at(Timestamp::from_secs_f64(6.0)), None);
        assert_eq!(ev.truth_at(Timestamp::from_secs_f64(5.0)), Some([5.0, 0.0, 1.0]));
    }
}
