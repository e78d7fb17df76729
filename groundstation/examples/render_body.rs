//! Renders the prepared anny body posed by prepared DeepMimic clips with the hil renderer and
//! writes contact sheets to `docs/`:
//! - `body-anny-walk.png`: six frames across one walk cycle, seen from the side-front;
//! - `body-anny-clips.png`: one frame each of kick, punch, jump, dance_a, run, cartwheel.
//!
//! ```text
//! cargo run -p aircap-groundstation --example render_body [-- OUT_DIR]
//! ```
//! Prints, per frame, the lowest vertex height above the ground (the clips' feet touch y = 0).

#[path = "support/draw.rs"]
mod draw;
#[path = "support/scene.rs"]
mod scene;

use std::path::PathBuf;

use aircap_body::MotionClip;
use aircap_protocol::camera::Intrinsics;
use anyhow::anyhow;
use nalgebra::Vector3;

const TILE_W: u32 = 300;
const TILE_H: u32 = 420;

/// One portrait frame of `clip` at `t_s`: the person faces NED heading `heading_deg`, the camera
/// stands 4.2 m south, 1.3 m up, looking at the pelvis height of a standing person.
fn frame(
    person: &scene::PreparedPerson,
    clip: &MotionClip,
    t_s: f64,
    heading_deg: f64,
    distance_m: f64,
) -> anyhow::Result<draw::Canvas> {
    let pose = person.clip_pose(clip, t_s);
    let posed = person.posed(&pose, heading_deg.to_radians(), Vector3::zeros());
    let lowest = posed.vertices_enu_m.iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
    println!(
        "{} t={t_s:.2} s: lowest vertex {lowest:+.3} m, head joint {:.2} m",
        clip.name, posed.joints_enu_m[15].z
    );
    let k = Intrinsics::from_hfov(TILE_W, TILE_H, 42f64.to_radians());
    let cam = scene::look_at(Vector3::new(0.0, -distance_m, 1.3), Vector3::new(0.0, 0.0, 0.95));
    let r = scene::render_view(&posed, &scene::flat_terrain(), &k, &cam, 2);
    if r.truth.person_box.is_none() {
        return Err(anyhow!("{} t={t_s}: the person is out of view", clip.name));
    }
    Ok(draw::Canvas::new(r.width_px, r.height_px, r.rgb))
}

fn sheet(tiles: &[draw::Canvas]) -> draw::Canvas {
    let mut s = draw::Canvas::new(
        TILE_W * tiles.len() as u32,
        TILE_H,
        vec![255; (TILE_W * tiles.len() as u32 * TILE_H * 3) as usize],
    );
    for (i, t) in tiles.iter().enumerate() {
        s.paste(t, i as u32 * TILE_W, 0);
    }
    s
}

fn main() -> anyhow::Result<()> {
    let out_dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../docs"));
    let models = scene::models_dir();
    let person = scene::PreparedPerson::load(&models, false).map_err(|e| anyhow!(e))?;
    let clip = |name: &str| {
        let p = models.join("motion").join(format!("{name}.npz"));
        MotionClip::load_npz(&p).map_err(|e| anyhow!("{}: {e} (run scripts/prepare-models.sh)", p.display()))
    };

    let walk = clip("walk")?;
    let d = walk.duration_s();
    let tiles = (0..6)
        .map(|i| frame(&person, &walk, d * i as f64 / 6.0, 120.0, 4.2))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let walk_png = out_dir.join("body-anny-walk.png");
    sheet(&tiles).save_png(&walk_png).map_err(|e| anyhow!(e))?;
    println!("wrote {}", walk_png.display());

    let picks = [
        ("kick", 0.55, 150.0),
        ("punch", 0.7, 150.0),
        ("jump", 0.9, 160.0),
        ("dance_a", 1.0, 200.0),
        ("run", 0.2, 110.0),
        ("cartwheel", 1.2, 100.0),
    ];
    let mut tiles = Vec::new();
    for (name, t_s, heading) in picks {
        tiles.push(frame(&person, &clip(name)?, t_s, heading, 5.0)?);
    }
    let clips_png = out_dir.join("body-anny-clips.png");
    sheet(&tiles).save_png(&clips_png).map_err(|e| anyhow!(e))?;
    println!("wrote {}", clips_png.display());
    Ok(())
}
