//! `--render-samples DIR`: fly the scenario's MAVs into formation around the person (8 m out,
//! 8 m up, cameras towards the person) in lock-step and save one PNG per MAV at a few moments.

use std::path::Path;

use aircap_hil::render::{Scene, png_bytes, render};
use aircap_hil::world::vehicle::autopilot::{Command, YawTarget};
use aircap_hil::world::vehicle::modes::CopterMode;
use aircap_hil::world::{SetpointPosition, SetpointRequest, VectorFrame, World};
use anyhow::Context;
use nalgebra::Vector3;

/// Simulated times (s) at which samples are taken: walking, and two in-place actions.
const SAMPLE_TIMES_S: [f64; 3] = [24.0, 40.0, 62.0];

pub fn render_samples(world: &mut World, dir: &Path, threads: usize) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    world.advance(4.0);
    for i in 0..world.num_mavs() {
        let results = [
            world.command(i, Command::SetMode(CopterMode::Guided)),
            world.command(i, Command::Arm),
            world.command(i, Command::Takeoff { altitude_m: 8.0 }),
        ];
        if results
            .iter()
            .any(|r| *r != aircap_hil::world::vehicle::autopilot::CommandResult::Accepted)
        {
            anyhow::bail!(
                "mav{}: could not take off: {results:?} {:?}",
                world.mav_id(i).0,
                world.drain_texts(i)
            );
        }
    }
    // Each MAV keeps the bearing from the person it started at (120° apart by default).
    let p0 = Vector3::from(world.person_truth().root_position_enu_m);
    let bearings: Vec<nalgebra::Vector2<f64>> = (0..world.num_mavs())
        .map(|i| {
            let b = (world.report(i).estimate.position_enu_m - p0).xy();
            if b.norm() > 1e-3 {
                b.normalize()
            } else {
                nalgebra::Vector2::new(0.0, -1.0)
            }
        })
        .collect();
    let mut written = Vec::new();
    for (k, t_sample) in SAMPLE_TIMES_S.iter().enumerate() {
        while world.elapsed_s() < *t_sample {
            // Formation: each MAV keeps its bearing from the person, 8 m out and 8 m up, facing it.
            let person = world.person_truth().root_position_enu_m;
            let p = Vector3::from(person);
            for (i, bearing) in bearings.iter().enumerate() {
                let me = world.report(i).estimate.position_enu_m;
                let b = bearing * 8.0;
                let goal = Vector3::new(p.x + b.x, p.y + b.y, p.z - 1.0 + 8.0);
                let to_person = p - goal;
                let yaw = to_person.x.atan2(to_person.y);
                let ned = aircap_protocol::frames::enu_to_ned(&(goal - me));
                let req = SetpointRequest {
                    position: Some(SetpointPosition::OffsetNed(ned)),
                    velocity_mps: None,
                    accel_mps2: None,
                    vector_frame: VectorFrame::Ned,
                    yaw: YawTarget::Heading(yaw),
                };
                let _ = world.setpoint(i, &req);
            }
            world.advance(0.1);
        }
        // One capture per MAV over the next frame period.
        let mut captures = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        while seen.len() < world.num_mavs() {
            for c in world.step().captures {
                if seen.insert(c.mav_index) {
                    captures.push(c);
                }
            }
        }
        for c in captures {
            let r = render(
                &Scene::new(world.terrain(), &c.posed_person()),
                world.intrinsics(),
                &c.camera_pose,
                threads,
            );
            let png = png_bytes(r.width_px, r.height_px, &r.rgb)?;
            let path = dir.join(format!("hil-sample-t{}-mav{}.png", SAMPLE_TIMES_S[k] as u32, c.mav.0));
            std::fs::write(&path, png).with_context(|| format!("writing {}", path.display()))?;
            println!("{} person box {:?}", path.display(), r.truth.person_box);
            written.push(path);
        }
    }
    println!("wrote {} sample frames", written.len());
    Ok(())
}
