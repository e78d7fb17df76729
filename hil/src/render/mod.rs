//! The camera renderer: a CPU rasteriser. Pure: scene + camera in, RGB8 image + ground truth out.
//!
//! The background is shaded per pixel as sky or textured terrain; ray–terrain hits are exact on
//! a coarse pixel grid and interpolated in between (`ground_grid`), texture noise comes from
//! precomputed lattices (`noise`). Its depth seeds the z-buffer, so terrain occludes the person
//! correctly; then the person's skinned mesh is rasterised (`person_raster`). The person box in
//! the truth is the tight box of the person's *visible* pixels.
//!
//! The background is split into horizontal bands rendered on `threads` scoped threads; the
//! pixels do not depend on the banding.

pub mod background;
pub mod ground_grid;
pub mod noise;
pub mod person_raster;

use aircap_protocol::camera::{Intrinsics, MIN_DEPTH_M};
use aircap_protocol::frames::CameraPose;
use aircap_protocol::messages::FrameTruth;
use nalgebra::Vector3;

use crate::world::person::PosedPerson;
use crate::world::terrain::Terrain;
use background::{Rgb, grass_per_footprint, haze_fast, hit_ground, sky_fast};
use ground_grid::{CELL_PX, Node, RowLerp, lerp_rows, node_row, pixel_ray_optical};

/// What the camera sees besides itself.
pub struct Scene<'a> {
    pub terrain: &'a Terrain,
    pub person: &'a PosedPerson,
    /// Unit vector towards the sun, world ENU.
    pub sun_enu: Vector3<f64>,
}

impl<'a> Scene<'a> {
    pub fn new(terrain: &'a Terrain, person: &'a PosedPerson) -> Self {
        // Mid-morning sun from the south-east, 50° high.
        let sun = Vector3::new(0.45, -0.45, 0.77).normalize();
        Scene {
            terrain,
            person,
            sun_enu: sun,
        }
    }
}

pub struct Rendered {
    pub width_px: u32,
    pub height_px: u32,
    /// Packed RGB8, row-major.
    pub rgb: Vec<u8>,
    pub truth: FrameTruth,
}

/// Things farther than this are sky.
const MAX_RANGE_M: f64 = 5000.0;

/// Display tone curve (a mild gamma), tabulated: one `powf` per pixel channel was a third of
/// the background cost.
static TONE: std::sync::LazyLock<[u8; 1024]> =
    std::sync::LazyLock::new(|| std::array::from_fn(|i| ((i as f32 / 1023.0).powf(1.0 / 1.15) * 255.0 + 0.5) as u8));

#[inline]
fn to_u8(c: Rgb) -> [u8; 3] {
    let t = &*TONE;
    // NaN clamps to NaN and casts to index 0.
    c.map(|v| t[((v.clamp(0.0, 1.0) * 1023.0 + 0.5) as usize).min(1023)])
}

/// Renders one frame.
pub fn render(scene: &Scene, k: &Intrinsics, pose: &CameraPose, threads: usize) -> Rendered {
    let (w, h) = (k.width_px as usize, k.height_px as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![f32::INFINITY; w * h];
    let threads = threads.clamp(1, 64).min(h.max(1));
    let shadow_centre = scene
        .person
        .joints_enu_m
        .first()
        .copied()
        .unwrap_or_else(Vector3::zeros);
    if threads == 1 {
        shade_background(scene, k, pose, &shadow_centre, 0, &mut rgb, &mut depth);
    } else if w > 0 {
        let rows_per = h.div_ceil(threads);
        std::thread::scope(|s| {
            for (band, (rgb_band, depth_band)) in rgb
                .chunks_mut(rows_per * w * 3)
                .zip(depth.chunks_mut(rows_per * w))
                .enumerate()
            {
                let y0 = band * rows_per;
                s.spawn(move || shade_background(scene, k, pose, &shadow_centre, y0, rgb_band, depth_band));
            }
        });
    }
    let visible = person_raster::raster_person(scene, k, pose, &mut rgb, &mut depth);
    let joints_px = scene
        .person
        .joints_enu_m
        .iter()
        .map(|j| {
            let p = pose.world_to_optical(j);
            if p.z > MIN_DEPTH_M {
                k.project(&p).map(|px| [px.x, px.y])
            } else {
                None
            }
        })
        .collect();
    Rendered {
        width_px: k.width_px,
        height_px: k.height_px,
        rgb,
        truth: FrameTruth {
            person_box: visible,
            joints_px,
            camera_pose: pose.to_wire(),
        },
    }
}

/// Shades rows `y0 ..` of the background into `rgb` / `depth` (whole rows).
fn shade_background(
    scene: &Scene,
    k: &Intrinsics,
    pose: &CameraPose,
    shadow_centre: &Vector3<f64>,
    y0: usize,
    rgb: &mut [u8],
    depth: &mut [f32],
) {
    let w = k.width_px as usize;
    if w == 0 {
        return;
    }
    let rows = depth.len() / w;
    let o = pose.position_enu_m;
    // Node rows above and below the current pixel row, and their blend for that row.
    let (mut upper, mut lower): (Vec<Node>, Vec<Node>) = (Vec::new(), Vec::new());
    let mut upper_gy: Option<usize> = None;
    let mut lerp = RowLerp::default();
    let inv_cell = 1.0 / CELL_PX as f64;
    for row in 0..rows {
        let y = y0 + row;
        let gy = y / CELL_PX;
        if upper_gy != Some(gy) {
            if upper_gy.map(|g| g + 1) == Some(gy) {
                std::mem::swap(&mut upper, &mut lower);
            } else {
                node_row(scene.terrain, k, pose, gy, MAX_RANGE_M, &mut upper);
            }
            node_row(scene.terrain, k, pose, gy + 1, MAX_RANGE_M, &mut lower);
            upper_gy = Some(gy);
        }
        lerp_rows(&upper, &lower, (y % CELL_PX) as f64 * inv_cell, &mut lerp);
        let (dirs, inv_ts, coarse) = (&lerp.dirs, &lerp.inv_ts, &lerp.coarse);
        let rgb_row = &mut rgb[row * w * 3..(row + 1) * w * 3];
        let depth_row = &mut depth[row * w..(row + 1) * w];
        for col in 0..w {
            let gx = col / CELL_PX;
            let fx = (col % CELL_PX) as f64 * inv_cell;
            let (it0, it1) = (inv_ts[gx], inv_ts[gx + 1]);
            // NaN marks a cell corner without a ground hit: exact per-pixel hit then.
            let (d, t, cell_coarse) = if it0.is_nan() || it1.is_nan() {
                let d = pose.enu_from_optical * pixel_ray_optical(k, col as f64, y as f64);
                // No interpolation in a cell touching the sky: an infinite extent forces sampling.
                (d, hit_ground(scene.terrain, &o, &d, MAX_RANGE_M), None)
            } else {
                let d = dirs[gx] + (dirs[gx + 1] - dirs[gx]) * fx;
                let f = fx as f32;
                let (c0, c1) = (coarse[gx], coarse[gx + 1]);
                let c = [
                    c0[0] + (c1[0] - c0[0]) * f,
                    c0[1] + (c1[1] - c0[1]) * f,
                    c0[2] + (c1[2] - c0[2]) * f,
                ];
                (d, Some(1.0 / (it0 + (it1 - it0) * fx)), Some(c))
            };
            let c = match t {
                Some(t) => {
                    let p = o + d * t;
                    let d_norm = d.norm();
                    let inv_d_norm = 1.0 / d_norm;
                    let range = t * d_norm;
                    // Footprint: metres covered by one pixel (range / fx), grazing angles
                    // stretch it; its inverse is what the texture needs.
                    let grazing = (-d.z * inv_d_norm).max(0.05);
                    let inv_footprint = grazing * k.fx_px / range;
                    let (dx, dy) = (p.x - shadow_centre.x, p.y - shadow_centre.y);
                    // The sun is high: a soft elliptical shadow under the person.
                    let sd = ((dx - 0.25) * (dx - 0.25) + (dy + 0.25) * (dy + 0.25)) * (1.0 / 0.20);
                    let shadow = (1.0 - sd).clamp(0.0, 1.0) as f32;
                    depth_row[col] = t as f32;
                    let (extent_m, c) = match cell_coarse {
                        Some(c) => (CELL_PX as f64 / inv_footprint, c),
                        None => (f64::INFINITY, [0.0; 3]),
                    };
                    haze_fast(grass_per_footprint(p.x, p.y, inv_footprint, shadow, extent_m, c), range)
                }
                None => sky_fast(&d),
            };
            rgb_row[col * 3..col * 3 + 3].copy_from_slice(&to_u8(c));
        }
    }
}

/// Encodes an RGB8 buffer as PNG.
pub fn png_bytes(width_px: u32, height_px: u32, rgb: &[u8]) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out).write_image_checked(rgb, width_px, height_px)?;
    Ok(out)
}

trait WriteChecked {
    fn write_image_checked(self, rgb: &[u8], w: u32, h: u32) -> Result<(), image::ImageError>;
}

impl<W: std::io::Write> WriteChecked for image::codecs::png::PngEncoder<W> {
    fn write_image_checked(self, rgb: &[u8], w: u32, h: u32) -> Result<(), image::ImageError> {
        use image::ImageEncoder;
        self.write_image(rgb, w, h, image::ExtendedColorType::Rgb8)
    }
}

#[cfg(test)]
mod tests;
