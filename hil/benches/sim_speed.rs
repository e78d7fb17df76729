//! Benchmarks (a plain bench binary, `harness = false`):
//! - simulated seconds per wall second for the default 3-MAV scenario, 60 s, flying, no rendering;
//! - rendering frames per second at 320×240, 640×480 and 1920×1080 (1 thread and all cores),
//!   the median of several timed batches (the machine is shared; the median resists bursts).
//!
//! `cargo bench -p aircap-hil --bench sim_speed`

use std::path::Path;
use std::time::Instant;

use aircap_body::BodyModel;
use aircap_hil::render::{Scene, render};
use aircap_hil::scenario::Scenario;
use aircap_hil::world::World;
use aircap_hil::world::vehicle::autopilot::Command;
use aircap_hil::world::vehicle::modes::CopterMode;
use aircap_protocol::camera::Intrinsics;

fn main() {
    let s = Scenario::default_scenario();
    let mut w = World::new(&s, BodyModel::embedded_default(), Path::new(".")).expect("default scenario");
    w.advance(4.0);
    for i in 0..w.num_mavs() {
        w.command(i, Command::SetMode(CopterMode::Guided));
        w.command(i, Command::Arm);
        w.command(i, Command::Takeoff { altitude_m: 8.0 });
    }
    let t0 = Instant::now();
    let mut captures = 0;
    let mut last = None;
    while w.elapsed_s() < 64.0 {
        let ev = w.step();
        captures += ev.captures.len();
        if let Some(c) = ev.captures.into_iter().next() {
            last = Some(c);
        }
        for i in 0..w.num_mavs() {
            std::hint::black_box(w.report(i));
        }
    }
    let wall = t0.elapsed().as_secs_f64();
    println!(
        "simulation: 3 MAVs × 60 s (400 Hz physics, {captures} camera triggers with person joints, no skinning or rendering): {wall:.3} s wall → {:.0} simulated s per wall s",
        60.0 / wall
    );

    let c = last.expect("captures happened");
    let t0 = Instant::now();
    let posed = c.posed_person();
    println!(
        "skinning the person mesh once: {:.2} ms",
        t0.elapsed().as_secs_f64() * 1e3
    );
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    for (wpx, hpx) in [(320, 240), (640, 480), (1920, 1080)] {
        let k = Intrinsics::from_hfov(wpx, hpx, 70f64.to_radians());
        for th in [1, threads] {
            let n = match wpx {
                ..400 => 40,
                400..1000 => 10,
                _ => 2,
            };
            let mut batches: Vec<(f64, Option<f64>)> = (0..5)
                .map(|_| {
                    let (t0, cpu0) = (Instant::now(), thread_cpu_s());
                    for _ in 0..n {
                        std::hint::black_box(render(&Scene::new(w.terrain(), &posed), &k, &c.camera_pose, th));
                    }
                    let cpu = cpu0.zip(thread_cpu_s()).map(|(a, b)| (b - a) / n as f64);
                    (t0.elapsed().as_secs_f64() / n as f64, cpu)
                })
                .collect();
            batches.sort_by(|a, b| a.0.total_cmp(&b.0));
            let (dt, cpu) = batches[batches.len() / 2];
            // With one thread the frame renders on this thread, so its CPU time is the frame's
            // cost without the time other processes held the core.
            let cpu = match (th, cpu) {
                (1, Some(c)) => format!(", {:.1} ms CPU → {:.1} FPS per core", c * 1e3, 1.0 / c),
                _ => String::new(),
            };
            println!(
                "render {wpx}×{hpx}, {th} thread(s): {:.1} ms/frame wall → {:.1} FPS{cpu} (median of 5 batches of {n})",
                dt * 1e3,
                1.0 / dt
            );
        }
    }
}

/// CPU time of the calling thread (Linux `/proc/thread-self/schedstat`, ns on CPU), if readable.
fn thread_cpu_s() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}
