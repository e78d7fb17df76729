//! CDT filter cost: `cargo bench -p aircap-perception --bench cdt_update`.
//! In-order updates, an out-of-order insertion 0.5 s back (replays ~6 steps), and the 30 Hz
//! estimate.

use std::hint::black_box;
use std::time::Instant;

use aircap_perception::cdt::{CdtFilter, CdtParams, PersonMeasurement};
use aircap_protocol::{MavId, Timestamp};
use nalgebra::{Matrix3, Vector3};

fn m(s: f64) -> PersonMeasurement {
    PersonMeasurement {
        stamp: Timestamp::from_secs_f64(1_765_000_000.0 + s),
        position_enu_m: Vector3::new(s.cos(), s.sin(), 0.9),
        cov_m2: Matrix3::from_diagonal(&Vector3::new(1.0, 0.2, 0.3)),
    }
}

fn time_per_op(label: &str, n: usize, mut op: impl FnMut(usize)) {
    let t = Instant::now();
    for i in 0..n {
        op(i);
    }
    println!(
        "{label}: {:.2} µs per call ({n} calls)",
        t.elapsed().as_secs_f64() * 1e6 / n as f64
    );
}

fn main() {
    let mut f = CdtFilter::new(MavId(0), CdtParams::default()).expect("params");
    time_per_op("add (in order)", 20_000, |i| {
        black_box(f.add_teammate(m(i as f64 / 12.0)));
    });
    let mut g = CdtFilter::new(MavId(0), CdtParams::default()).expect("params");
    time_per_op("add (0.5 s late, replay)", 20_000, |i| {
        let s = i as f64 / 12.0;
        if i % 2 == 0 {
            black_box(g.add_own(m(s)));
        } else {
            black_box(g.add_teammate(m(s - 0.5)));
        }
    });
    time_per_op("predict_to + estimate (30 Hz output)", 20_000, |i| {
        // Within the track's life (it resets after 10 s without measurements).
        f.predict_to(Timestamp::from_secs_f64(
            1_765_000_000.0 + 19_999.0 / 12.0 + (i % 150) as f64 / 30.0,
        ));
        let e = f.estimate();
        assert!(
            e.status != aircap_protocol::TrackStatus::Searching,
            "bench must measure a live track"
        );
        black_box(e);
    });
}
