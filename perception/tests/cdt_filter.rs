//! The CDT filter on synthetic data: 3 MAVs 8 m up and 8 m out around a walking person, MAV 0's
//! GPS off by 1 m. Measurements are the person's body centre plus the observer's bias plus
//! noise that is long along the viewing ray (as box projection gives).

use aircap_perception::cdt::{CdtFilter, CdtParams, MeasurementOutcome, PersonMeasurement};
use aircap_protocol::{MavId, Timestamp, TrackStatus};
use nalgebra::{Matrix3, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const T0_S: f64 = 1_765_000_000.0;
const DET_HZ: f64 = 4.0;

fn t(s: f64) -> Timestamp {
    Timestamp::from_secs_f64(T0_S + s)
}

/// Person walking a 6 m-radius circle at 1 m/s, body centre 0.9 m up.
fn person_at(s: f64) -> Vector3<f64> {
    let w = 1.0 / 6.0;
    Vector3::new(6.0 * (w * s).cos(), 6.0 * (w * s).sin(), 0.9)
}

/// MAV i hovers 8 m out (bearing 120° apart, following the person) and 8 m up.
fn mav_at(i: usize, s: f64) -> Vector3<f64> {
    let a = i as f64 * 2.0 * std::f64::consts::PI / 3.0;
    person_at(s) + Vector3::new(8.0 * a.cos(), 8.0 * a.sin(), 7.1)
}

fn bias(i: usize) -> Vector3<f64> {
    if i == 0 {
        Vector3::new(0.8, -0.6, 0.0)
    } else {
        Vector3::zeros()
    }
}

/// Covariance σ_along along the ray, σ_across across it.
fn ray_cov(from: &Vector3<f64>, to: &Vector3<f64>, sigma_along: f64, sigma_across: f64) -> Matrix3<f64> {
    let d = (to - from).normalize();
    let p = d * d.transpose();
    p * sigma_along.powi(2) + (Matrix3::identity() - p) * sigma_across.powi(2)
}

#[derive(Debug, Clone, Copy)]
struct Shot {
    observer: usize,
    m: PersonMeasurement,
}

/// Every MAV's measurements, in stamp order; MAV i's cameras run at 4 Hz, staggered.
fn shots(duration_s: f64, seed: u64) -> Vec<Shot> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0, 1.0).unwrap();
    let mut out = Vec::new();
    let steps = (duration_s * DET_HZ) as usize;
    for k in 0..steps {
        for i in 0..3 {
            let s = k as f64 / DET_HZ + i as f64 * 0.07;
            let truth = person_at(s);
            let cam = mav_at(i, s);
            let cov = ray_cov(&cam, &truth, 1.2, 0.15);
            let chol = cov.cholesky().unwrap().l();
            let noise = chol * Vector3::new(n.sample(&mut rng), n.sample(&mut rng), n.sample(&mut rng));
            out.push(Shot {
                observer: i,
                m: PersonMeasurement {
                    stamp: t(s),
                    position_enu_m: truth + bias(i) + noise,
                    cov_m2: cov,
                },
            });
        }
    }
    out.sort_by_key(|s| s.m.stamp);
    out
}

fn feed(f: &mut CdtFilter, me: usize, s: &Shot) -> MeasurementOutcome {
    if s.observer == me {
        f.add_own(s.m)
    } else {
        f.add_teammate(s.m)
    }
}

fn filter(me: usize) -> CdtFilter {
    CdtFilter::new(MavId(me as u16), CdtParams::default()).unwrap()
}

/// Runs the three filters in lock step at 30 Hz for 60 s; returns per MAV the RMS and worst
/// position error after 20 s and the final offset.
fn run_team() -> Vec<(f64, f64, Vector3<f64>)> {
    let data = shots(60.0, 1);
    let mut filters: Vec<CdtFilter> = (0..3).map(filter).collect();
    let mut stats = [(0.0, 0.0f64, 0usize); 3];
    let mut next = 0;
    for k in 0..(60 * 30) {
        let now = k as f64 / 30.0;
        while next < data.len() && data[next].m.stamp <= t(now) {
            let s = data[next];
            for (me, f) in filters.iter_mut().enumerate() {
                if s.observer == me {
                    f.add_own(s.m);
                } else {
                    f.add_teammate(s.m);
                }
            }
            next += 1;
        }
        for (me, f) in filters.iter_mut().enumerate() {
            f.predict_to(t(now));
            let e = f.estimate();
            if now > 20.0 {
                assert_eq!(e.status, TrackStatus::Tracking, "mav{me} at {now}");
                let err = (Vector3::from(e.position_enu_m) - person_at(now)).norm();
                stats[me].0 += err * err;
                stats[me].1 = stats[me].1.max(err);
                stats[me].2 += 1;
            }
        }
    }
    for f in &filters {
        assert!(
            f.counters().accepted as usize > data.len() * 9 / 10,
            "{:?}",
            f.counters()
        );
    }
    stats
        .iter()
        .zip(&filters)
        .map(|(s, f)| ((s.0 / s.2 as f64).sqrt(), s.1, f.self_offset_enu_m()))
        .collect()
}

#[test]
fn three_mavs_track_a_walking_person_and_mav0_learns_its_bias() {
    // Each filter treats teammates' biases as noise (the original's model): MAV 0, whose
    // teammates are unbiased, tracks best and finds its 1 m bias; MAV 1 and 2 absorb part of
    // MAV 0's bias into their own offsets (only relative offsets are observable), yet stay
    // within a metre.
    let out = run_team();
    for (me, (rms, worst, offset)) in out.iter().enumerate() {
        eprintln!(
            "mav{me}: rms {rms:.3} m, worst {worst:.3} m, offset {:?}",
            offset.as_slice()
        );
        assert!(
            *rms < 0.9 && *worst < 1.3,
            "mav{me}: rms {rms:.2} m, worst {worst:.2} m after convergence"
        );
    }
    assert!(out[0].0 < 0.3 && out[0].1 < 0.6, "mav0: {:?}", out[0]);
    assert!(
        (out[0].2 - bias(0)).xy().norm() < 0.25,
        "mav0 offset {:?} vs {:?}",
        out[0].2,
        bias(0)
    );
}

#[test]
fn late_and_out_of_order_measurements_give_the_in_order_result() {
    let data = shots(20.0, 2);
    let mut in_order = filter(0);
    for s in &data {
        feed(&mut in_order, 0, s);
    }
    // Same data, each delayed by 0..0.5 s (teammates' over the network), arriving shuffled.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let u = rand_distr::Uniform::new(0.0, 0.5).unwrap();
    let mut arrivals: Vec<(f64, Shot)> = data
        .iter()
        .map(|s| (s.m.stamp.seconds_since(t(0.0)) + u.sample(&mut rng), *s))
        .collect();
    arrivals.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut late = filter(0);
    let mut reordered = 0;
    for (arrival_s, s) in &arrivals {
        late.predict_to(t(*arrival_s));
        match feed(&mut late, 0, s) {
            MeasurementOutcome::Accepted { reordered: true } => reordered += 1,
            MeasurementOutcome::TooLate => panic!("a 0.5 s late measurement was refused"),
            _ => {}
        }
    }
    assert!(reordered > 20, "only {reordered} arrived out of order");
    let end = t(20.5);
    in_order.predict_to(end);
    late.predict_to(end);
    let (a, b) = (in_order.estimate(), late.estimate());
    for k in 0..3 {
        assert!((a.position_enu_m[k] - b.position_enu_m[k]).abs() < 1e-6, "{a:?}\n{b:?}");
        assert!((a.velocity_enu_mps[k] - b.velocity_enu_mps[k]).abs() < 1e-6);
        assert!((a.self_offset_enu_m[k] - b.self_offset_enu_m[k]).abs() < 1e-6);
    }
    assert_eq!(in_order.counters().accepted, late.counters().accepted);
}

#[test]
fn a_false_positive_burst_is_rejected() {
    let data = shots(30.0, 4);
    let mut f = filter(1);
    let mut next = 0;
    let mut gated = 0;
    for k in 0..(30 * 30) {
        let now = k as f64 / 30.0;
        while next < data.len() && data[next].m.stamp <= t(now) {
            feed(&mut f, 1, &data[next]);
            next += 1;
        }
        // 20–22 s: the own detector fires on a bush 6 m away, 10 Hz.
        if (20.0..22.0).contains(&now) && k % 3 == 0 {
            let bush = person_at(now) + Vector3::new(-4.0, 4.5, -0.5);
            let cam = mav_at(1, now);
            let m = PersonMeasurement {
                stamp: t(now),
                position_enu_m: bush,
                cov_m2: ray_cov(&cam, &bush, 1.2, 0.15),
            };
            if f.add_own(m) == MeasurementOutcome::Gated {
                gated += 1;
            }
        }
        f.predict_to(t(now));
        if now > 15.0 {
            let err = (Vector3::from(f.estimate().position_enu_m) - person_at(now)).norm();
            assert!(err < 0.9, "error {err:.2} m at {now:.2} s");
        }
    }
    assert_eq!(gated, 20, "every false positive should be gated");
}

#[test]
fn the_track_resets_after_ten_silent_seconds_and_restarts() {
    let mut f = filter(0);
    let m = |s: f64| PersonMeasurement {
        stamp: t(s),
        position_enu_m: Vector3::new(1.0, 2.0, 0.9),
        cov_m2: Matrix3::identity() * 0.1,
    };
    assert_eq!(f.estimate().status, TrackStatus::Searching);
    assert!(matches!(f.add_teammate(m(0.0)), MeasurementOutcome::Accepted { .. }));
    f.predict_to(t(0.5));
    assert_eq!(f.estimate().status, TrackStatus::Tracking);
    f.predict_to(t(5.0));
    assert_eq!(f.estimate().status, TrackStatus::Coasting);
    f.predict_to(t(10.5));
    assert_eq!(f.estimate().status, TrackStatus::Searching);
    assert_eq!(f.counters().resets, 1);
    // Older than the reset: refused; new: a fresh track.
    assert_eq!(f.add_teammate(m(0.2)), MeasurementOutcome::TooLate);
    assert!(matches!(f.add_teammate(m(11.0)), MeasurementOutcome::Accepted { .. }));
    f.predict_to(t(11.0));
    let e = f.estimate();
    assert_eq!(e.status, TrackStatus::Tracking);
    assert!((Vector3::from(e.position_enu_m) - Vector3::new(1.0, 2.0, 0.9)).norm() < 0.05);
    assert!(aircap_protocol::validate::Validate::validate(&e).is_ok());
}

#[test]
fn bad_input_is_refused_not_fatal() {
    let mut f = filter(0);
    let m = PersonMeasurement {
        stamp: t(0.0),
        position_enu_m: Vector3::new(f64::NAN, 0.0, 0.0),
        cov_m2: Matrix3::identity(),
    };
    assert_eq!(f.add_own(m), MeasurementOutcome::Invalid);
    assert_eq!(
        f.add_candidates(aircap_perception::cdt::Observer::Own, vec![]),
        MeasurementOutcome::Invalid
    );
    let bad = CdtParams {
        gate_sigma: -1.0,
        ..CdtParams::default()
    };
    assert!(
        CdtFilter::new(MavId(0), bad)
            .unwrap_err()
            .to_string()
            .contains("gate_sigma")
    );
}

#[test]
fn a_steady_flow_of_late_measurements_is_tracking_not_coasting() {
    // Every measurement arrives 1.2 s after its image was taken (render, network, detector
    // under load): the status follows the flow of arrivals, the data age stays visible.
    let mut f = filter(0);
    let mut statuses = Vec::new();
    for k in 0..100 {
        let arrival_s = 1.2 + k as f64 * 0.2;
        let image_s = arrival_s - 1.2;
        f.predict_to(t(arrival_s));
        let outcome = f.add_teammate(PersonMeasurement {
            stamp: t(image_s),
            position_enu_m: person_at(image_s),
            cov_m2: Matrix3::identity() * 0.05,
        });
        assert!(
            matches!(outcome, MeasurementOutcome::Accepted { .. }),
            "{k}: {outcome:?}"
        );
        f.predict_to(t(arrival_s + 0.1));
        let e = f.estimate();
        assert!((f.now().seconds_since(e.last_update) - 1.3).abs() < 1e-6);
        statuses.push(e.status);
    }
    assert!(statuses.iter().all(|s| *s == TrackStatus::Tracking), "{statuses:?}");
    // The flow stops: coasting once nothing has arrived for longer than coasting_after_s.
    f.predict_to(t(1.2 + 99.0 * 0.2 + 1.5));
    assert_eq!(f.estimate().status, TrackStatus::Coasting);
}

#[test]
fn state_at_a_past_image_time_uses_the_cached_history() {
    let mut f = filter(0);
    let data = shots(10.0, 3);
    for s in &data {
        feed(&mut f, 0, s);
    }
    f.predict_to(t(10.0));
    // The track at a past image time is much closer to where the person was then than the
    // current estimate is (the person walks 1 m/s).
    let past_s = 8.5;
    let then = f.state_at(t(past_s)).expect("inside the cache");
    let err_then = (then.position() - person_at(past_s)).norm();
    let err_now = (f.state().unwrap().position() - person_at(past_s)).norm();
    assert!(err_then < 0.8, "state_at error {err_then}");
    assert!(err_now > err_then + 0.5, "now {err_now} vs then {err_then}");
    assert_eq!(then.t, t(past_s));
    // Older than the cache: unknown rather than wrong.
    assert!(f.state_at(t(0.1)).is_none());
}
