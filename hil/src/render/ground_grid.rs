//! Ray–terrain hits on a coarse pixel grid, interpolated in between.
//!
//! Exact hits (three height-field evaluations each) at every `CELL_PX`-th pixel; inside a cell
//! whose four corners all hit the ground, the world ray and the *inverse* ray parameter are
//! interpolated bilinearly. With optical rays scaled to z = 1 both are exactly linear in pixel
//! coordinates for a plane (t = h / (n·d)), so only the hills' curvature within a cell is
//! approximated. Cells touching the sky fall back to exact per-pixel hits.
//!
//! Grid nodes sit at fixed image coordinates, so a band of rows gives the same pixels whatever
//! the banding.

use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;
use nalgebra::Vector3;

use super::background::{coarse_noise, hit_ground};
use crate::world::terrain::Terrain;

pub const CELL_PX: usize = 8;

/// A grid node: the world ray through it (optical z = 1) and 1/t of its ground hit, when any.
#[derive(Debug, Clone, Copy)]
pub struct Node {
    pub dir_enu: Vector3<f64>,
    pub inv_t: Option<f64>,
    /// `coarse_noise` at the hit (zeros without one).
    pub coarse: [f32; 3],
}

/// Optical ray through pixel (u, v), scaled to z = 1.
pub fn pixel_ray_optical(k: &Intrinsics, u: f64, v: f64) -> Vector3<f64> {
    if k.distortion.iter().all(|d| *d == 0.0) {
        Vector3::new((u - k.cx_px) / k.fx_px, (v - k.cy_px) / k.fy_px, 1.0)
    } else {
        let r = k.unproject(&nalgebra::Vector2::new(u, v));
        r / r.z.max(1e-9)
    }
}

/// Grid columns needed to cover an image `width_px` wide (the last one may lie past the edge).
pub fn grid_columns(width_px: usize) -> usize {
    width_px.saturating_sub(1) / CELL_PX + 2
}

/// One row of nodes at image row `gy * CELL_PX`.
pub fn node_row(
    terrain: &Terrain,
    k: &Intrinsics,
    pose: &CameraPose,
    gy: usize,
    max_range_m: f64,
    out: &mut Vec<Node>,
) {
    let cols = grid_columns(k.width_px as usize);
    out.clear();
    let v = (gy * CELL_PX) as f64;
    for gx in 0..cols {
        let d = pose.enu_from_optical * pixel_ray_optical(k, (gx * CELL_PX) as f64, v);
        let t = hit_ground(terrain, &pose.position_enu_m, &d, max_range_m);
        let coarse = t.map_or([0.0; 3], |t| {
            let p = pose.position_enu_m + d * t;
            coarse_noise(p.x, p.y)
        });
        out.push(Node {
            dir_enu: d,
            inv_t: t.map(|t| 1.0 / t),
            coarse,
        });
    }
}

/// Nodes interpolated to one pixel row, per grid column.
#[derive(Debug, Default)]
pub struct RowLerp {
    pub dirs: Vec<Vector3<f64>>,
    /// 1/t, NaN where the node above or below misses the ground.
    pub inv_ts: Vec<f64>,
    pub coarse: Vec<[f32; 3]>,
}

pub fn lerp_rows(upper: &[Node], lower: &[Node], frac: f64, out: &mut RowLerp) {
    out.dirs.clear();
    out.inv_ts.clear();
    out.coarse.clear();
    let f = frac as f32;
    for (a, b) in upper.iter().zip(lower) {
        out.dirs.push(a.dir_enu + (b.dir_enu - a.dir_enu) * frac);
        out.inv_ts.push(match (a.inv_t, b.inv_t) {
            (Some(x), Some(y)) => x + (y - x) * frac,
            _ => f64::NAN,
        });
        out.coarse
            .push(std::array::from_fn(|i| a.coarse[i] + (b.coarse[i] - a.coarse[i]) * f));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::TerrainConfig;
    use aircap_protocol::frames::{CameraMount, enu_from_frd_euler};

    /// Interpolated hits lie on the hilly terrain to within a few centimetres at 8 m altitude.
    #[test]
    fn interpolated_hits_stay_on_the_terrain() {
        let terrain = Terrain::new(TerrainConfig::default());
        let k = Intrinsics::from_hfov(320, 240, 70f64.to_radians());
        let mount = CameraMount::pitched(45f64.to_radians(), 0.0, [0.0; 3]);
        let pose = mount.camera_pose(&Vector3::new(2.0, -8.0, 8.0), &enu_from_frd_euler(0.0, 0.0, 0.3));
        let (mut up, mut lo, mut row) = (vec![], vec![], RowLerp::default());
        node_row(&terrain, &k, &pose, 20, 5000.0, &mut up);
        node_row(&terrain, &k, &pose, 21, 5000.0, &mut lo);
        lerp_rows(&up, &lo, 0.375, &mut row);
        let (dirs, inv) = (&row.dirs, &row.inv_ts);
        let mut checked = 0;
        for gx in 0..dirs.len() - 1 {
            let (d, it) = (
                dirs[gx] + (dirs[gx + 1] - dirs[gx]) * 0.5,
                inv[gx] + (inv[gx + 1] - inv[gx]) * 0.5,
            );
            assert!(it.is_finite() && it > 0.0, "column {gx} sees the ground");
            let p = pose.position_enu_m + d / it;
            assert!((p.z - terrain.height_m(p.x, p.y)).abs() < 0.03, "column {gx}: {p:?}");
            checked += 1;
        }
        assert_eq!(checked, grid_columns(320) - 1);
        // A row of nodes above the horizon has no hits.
        let mut sky_row = vec![];
        let level = CameraMount::pitched(-10f64.to_radians(), 0.0, [0.0; 3])
            .camera_pose(&Vector3::new(0.0, 0.0, 8.0), &enu_from_frd_euler(0.0, 0.0, 0.0));
        node_row(&terrain, &k, &level, 0, 5000.0, &mut sky_row);
        assert!(sky_row.iter().all(|n| n.inv_t.is_none()));
    }
}
