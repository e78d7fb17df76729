//! The safety layer never outputs a setpoint that violates the limits, for arbitrary inputs.

use aircap_companion::safety::{Fence, Intervention, Limits, SafetyFilter, SafetyInputs, Setpoint, Teammate};
use aircap_protocol::Timestamp;
use nalgebra::{Vector2, Vector3};
use proptest::prelude::*;

fn limits(fence: Fence, min_alt: f64, band: f64, vh: f64, vz: f64, a: f64, sep: f64) -> Limits {
    Limits {
        fence,
        min_altitude_m: min_alt,
        max_altitude_m: min_alt + band,
        max_horizontal_speed_mps: vh,
        max_vertical_speed_mps: vz,
        max_acceleration_mps2: a,
        min_separation_m: sep,
        teammate_stale_s: 2.0,
        plan_stale_s: 1.0,
        teammate_max_speed_mps: 13.0,
    }
}

fn any_fence() -> impl Strategy<Value = Fence> {
    prop_oneof![
        (5.0..100.0f64).prop_map(|r| Fence::Cylinder { radius_m: r }),
        (-100.0..0.0f64, 5.0..100.0f64, -100.0..0.0f64, 5.0..100.0f64).prop_map(|(e0, ew, n0, nw)| Fence::Box {
            east_min_m: e0,
            east_max_m: e0 + ew,
            north_min_m: n0,
            north_max_m: n0 + nw
        }),
    ]
}

/// Finite values of every magnitude, plus the non-finite ones.
fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => -200.0..200.0f64,
        1 => -1e12..1e12f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(f64::NEG_INFINITY),
    ]
}

fn wild3() -> impl Strategy<Value = [f64; 3]> {
    [wild(), wild(), wild()]
}

#[derive(Debug, Clone)]
struct Step {
    dt_ms: i64,
    desired: Option<([f64; 3], [f64; 3], f64, i64)>,
    vehicle_p: [f64; 3],
    vehicle_v: [f64; 3],
    mates: Vec<([f64; 3], i64)>,
}

fn step() -> impl Strategy<Value = Step> {
    (
        prop_oneof![8 => 1i64..150, 1 => 0i64..1, 1 => 150i64..3000, 1 => -200i64..0],
        proptest::option::weighted(0.9, (wild3(), wild3(), wild(), -3000i64..500)),
        wild3(),
        wild3(),
        proptest::collection::vec(([-60.0..60.0f64, -60.0..60.0f64, -5.0..30.0f64], -3000i64..500), 0..4),
    )
        .prop_map(|(dt_ms, desired, vehicle_p, vehicle_v, mates)| Step {
            dt_ms,
            desired,
            vehicle_p,
            vehicle_v,
            mates,
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn no_output_ever_violates_the_limits(
        fence in any_fence(),
        min_alt in 0.0..10.0f64,
        band in 1.0..40.0f64,
        vh in 0.5..15.0f64,
        vz in 0.2..5.0f64,
        a in 0.5..10.0f64,
        sep in 0.0..6.0f64,
        steps in proptest::collection::vec(step(), 1..60),
    ) {
        let l = limits(fence, min_alt, band, vh, vz, a, sep);
        let mut f = SafetyFilter::new(l);
        let mut now = Timestamp::from_secs_f64(1000.0);
        let mut prev: Option<(Setpoint, Timestamp)> = None;
        for s in &steps {
            now = now.plus_nanos(s.dt_ms * 1_000_000);
            let mates: Vec<Teammate> =
                s.mates.iter().map(|(p, age_ms)| Teammate::hovering(*p, now.plus_nanos(-age_ms * 1_000_000))).collect();
            let desired = s.desired.map(|(p, v, yaw, age_ms)| {
                (Setpoint { position_enu_m: p, velocity_enu_mps: v, yaw_ned_rad: yaw }, now.plus_nanos(-age_ms * 1_000_000))
            });
            let out = f.step(&SafetyInputs {
                now,
                receipt_now_s: now.as_secs_f64(),
                desired,
                vehicle_position_enu_m: s.vehicle_p,
                vehicle_velocity_enu_mps: s.vehicle_v,
                vehicle_yaw_ned_rad: 0.3,
                teammates: &mates,
            });
            let Some(out) = out else {
                // Only possible without any finite reference so far.
                prop_assert!(prev.is_none());
                prop_assert!(!s.vehicle_p.iter().all(|x| x.is_finite()));
                continue;
            };
            let sp = out.setpoint;
            prop_assert!(sp.is_finite(), "{sp:?}");
            prop_assert!(l.contains(&sp.position_enu_m), "outside fence: {sp:?} {l:?}");
            let v = sp.velocity_enu_mps;
            prop_assert!(Vector2::new(v[0], v[1]).norm() <= vh + 1e-9, "horizontal speed {v:?}");
            prop_assert!(v[2].abs() <= vz + 1e-9, "vertical speed {v:?}");
            prop_assert!(sp.yaw_ned_rad > -std::f64::consts::PI - 1e-12 && sp.yaw_ned_rad <= std::f64::consts::PI + 1e-12);
            if let Some((p, t)) = prev
                && !out.has(Intervention::Restart)
                && !out.has(Intervention::Separation)
            {
                let dt = now.seconds_since(t);
                let dv = (Vector3::from(v) - Vector3::from(p.velocity_enu_mps)).norm();
                prop_assert!(dv <= a * dt + 1e-9, "acceleration {dv} in {dt} s > {a}");
                let step_m = (Vector3::from(sp.position_enu_m) - Vector3::from(p.position_enu_m)).norm();
                let vmax = (vh * vh + vz * vz).sqrt();
                prop_assert!(step_m <= vmax * dt + 1e-6, "reference jumped {step_m} m in {dt} s");
            }
            if !out.has(Intervention::SeparationUnresolved) && sep > 0.0 {
                for m in &mates {
                    let age = now.seconds_since(m.stamp);
                    if (-2.0..=2.0).contains(&age) {
                        let d = (Vector3::from(sp.position_enu_m) - Vector3::from(m.position_enu_m)).norm();
                        prop_assert!(d >= sep - 1e-9, "separation {d} < {sep}");
                    }
                }
            }
            prev = Some((sp, now));
        }
    }

    /// With one teammate and room in the fence, separation is always resolved.
    #[test]
    fn a_single_teammate_is_always_avoided(
        mate in [-20.0..20.0f64, -20.0..20.0f64, 3.0..17.0f64],
        goal in [-30.0..30.0f64, -30.0..30.0f64, 0.0..25.0f64],
        start in [-20.0..20.0f64, -20.0..20.0f64, 2.0..20.0f64],
        sep in 1.0..4.0f64,
    ) {
        let l = limits(Fence::Cylinder { radius_m: 40.0 }, 2.0, 18.0, 5.0, 1.0, 3.0, sep);
        let mut f = SafetyFilter::new(l);
        let mut now = Timestamp::from_secs_f64(50.0);
        let mates = [Teammate::hovering(mate, now)];
        for _ in 0..40 {
            now = now.plus_nanos(50_000_000);
            let out = f
                .step(&SafetyInputs {
                    now,
                    receipt_now_s: now.as_secs_f64(),
                    desired: Some((Setpoint { position_enu_m: goal, velocity_enu_mps: [0.0; 3], yaw_ned_rad: 0.0 }, now)),
                    vehicle_position_enu_m: start,
                    vehicle_velocity_enu_mps: [0.0; 3],
                    vehicle_yaw_ned_rad: 0.0,
                    teammates: &[Teammate { stamp: now, ..mates[0] }],
                })
                .unwrap();
            prop_assert!(!out.has(Intervention::SeparationUnresolved));
            let d = (Vector3::from(out.setpoint.position_enu_m) - Vector3::from(mate)).norm();
            prop_assert!(d >= sep - 1e-9);
        }
    }
}

#[test]
fn converges_to_a_reachable_goal_and_reports_fence_clamps() {
    let l = limits(Fence::Cylinder { radius_m: 30.0 }, 2.0, 18.0, 5.0, 1.0, 3.0, 3.0);
    let mut f = SafetyFilter::new(l);
    let mut now = Timestamp::from_secs_f64(10.0);
    let goal = [10.0, 5.0, 8.0];
    let mut last = None;
    for _ in 0..400 {
        now = now.plus_nanos(50_000_000);
        let out = f
            .step(&SafetyInputs {
                now,
                receipt_now_s: now.as_secs_f64(),
                desired: Some((
                    Setpoint {
                        position_enu_m: goal,
                        velocity_enu_mps: [0.0; 3],
                        yaw_ned_rad: 1.0,
                    },
                    now,
                )),
                vehicle_position_enu_m: [0.0, 0.0, 2.0],
                vehicle_velocity_enu_mps: [0.0; 3],
                vehicle_yaw_ned_rad: 0.0,
                teammates: &[],
            })
            .unwrap();
        last = Some(out);
    }
    let out = last.unwrap();
    let err = (Vector3::from(out.setpoint.position_enu_m) - Vector3::from(goal)).norm();
    assert!(
        err < 0.05,
        "reference {:?} did not reach {goal:?}",
        out.setpoint.position_enu_m
    );
    assert!((out.setpoint.yaw_ned_rad - 1.0).abs() < 1e-12);

    // A goal outside the fence is clamped onto it and a too-fast (tangential) velocity is
    // limited, and both are said so.
    let out = f
        .step(&SafetyInputs {
            now: now.plus_nanos(50_000_000),
            receipt_now_s: now.plus_nanos(50_000_000).as_secs_f64(),
            desired: Some((
                Setpoint {
                    position_enu_m: [100.0, 0.0, 50.0],
                    velocity_enu_mps: [0.0, 9.0, 0.0],
                    yaw_ned_rad: 0.0,
                },
                now,
            )),
            vehicle_position_enu_m: [0.0, 0.0, 2.0],
            vehicle_velocity_enu_mps: [0.0; 3],
            vehicle_yaw_ned_rad: 0.0,
            teammates: &[],
        })
        .unwrap();
    assert!(out.has(Intervention::Fence) && out.has(Intervention::Speed));
}

#[test]
fn a_stale_plan_holds() {
    let l = limits(Fence::Cylinder { radius_m: 30.0 }, 2.0, 18.0, 5.0, 1.0, 3.0, 3.0);
    let mut f = SafetyFilter::new(l);
    let t0 = Timestamp::from_secs_f64(10.0);
    let plan = Setpoint {
        position_enu_m: [20.0, 0.0, 8.0],
        velocity_enu_mps: [0.0; 3],
        yaw_ned_rad: 0.0,
    };
    let out = f
        .step(&SafetyInputs {
            now: t0,
            receipt_now_s: t0.as_secs_f64(),
            desired: Some((plan, t0.plus_secs(-5.0))),
            vehicle_position_enu_m: [0.0, 0.0, 8.0],
            vehicle_velocity_enu_mps: [0.0; 3],
            vehicle_yaw_ned_rad: 0.0,
            teammates: &[],
        })
        .unwrap();
    assert!(out.has(Intervention::StalePlan));
    assert_eq!(out.setpoint.position_enu_m, [0.0, 0.0, 8.0]);
}

/// Review s6 m4: a teammate 45° below, the vehicle flying at it horizontally at 5 m/s. The
/// away velocity the closing bound adds is mostly vertical, and the 1 m/s vertical limit used
/// to cut it afterwards (leaving 1.5 m/s of closing where 0.93 m/s was allowed). Now the
/// reference's closing speed stays within the bound, and its velocity within the limits.
#[test]
fn the_closing_bound_survives_the_speed_limits() {
    use aircap_companion::safety::closing::{BRAKE_FRACTION, MARGIN_M, max_closing_mps};
    let l = limits(Fence::Cylinder { radius_m: 40.0 }, 2.0, 18.0, 5.0, 1.0, 3.0, 3.0);
    let mut f = SafetyFilter::new(l);
    let now = Timestamp::from_secs_f64(10.0);
    let own = Vector3::new(0.0, 0.0, 10.0);
    let d = 5.0;
    let mate = own + Vector3::new(-1.0, 0.0, -1.0) * (d / 2f64.sqrt());
    let out = f
        .step(&SafetyInputs {
            now,
            receipt_now_s: now.as_secs_f64(),
            desired: Some((
                Setpoint {
                    position_enu_m: [-30.0, 0.0, 10.0],
                    velocity_enu_mps: [-5.0, 0.0, 0.0],
                    yaw_ned_rad: 0.0,
                },
                now,
            )),
            vehicle_position_enu_m: own.into(),
            vehicle_velocity_enu_mps: [-5.0, 0.0, 0.0],
            vehicle_yaw_ned_rad: 0.0,
            teammates: &[Teammate::hovering(mate.into(), now)],
        })
        .unwrap();
    let v = Vector3::from(out.setpoint.velocity_enu_mps);
    let away = (own - mate).normalize();
    let closing = -v.dot(&away);
    let c_max = max_closing_mps(0.5 * (d - 3.0 - MARGIN_M), BRAKE_FRACTION * 3.0);
    assert!(out.has(Intervention::Separation));
    assert!(
        closing <= c_max + 1e-9,
        "closing {closing} m/s > bound {c_max} m/s (v {v:?})"
    );
    assert!(
        Vector2::new(v.x, v.y).norm() <= 5.0 + 1e-9 && v.z.abs() <= 1.0 + 1e-9,
        "{v:?}"
    );
}
