//! The camera renderer: a CPU rasteriser. Pure: scene + camera in, RGB8 image + ground truth out.
//!
//! Per pixel, the background ray is shaded as sky or textured terrain (its depth seeds the
//! z-buffer, so terrain occludes the person correctly); then the person's skinned mesh is
//! rasterised with a z-buffer (perspective-correct depth), flat-shaded per triangle under a sun
//! with ambient light, coloured by body part (skin, hair, shirt, trousers, shoes). The person
//! box in the truth is the tight box of the person's *visible* pixels.
//!
//! The background is split into horizontal bands rendered on `threads` scoped threads.

pub mod background;

use aircap_body::BodyPart;
use aircap_protocol::camera::{Intrinsics, MIN_DEPTH_M};
use aircap_protocol::frames::CameraPose;
use aircap_protocol::messages::{FrameTruth, PixelRect};
use nalgebra::Vector3;

use crate::world::person::PosedPerson;
use crate::world::terrain::Terrain;
use background::{Rgb, grass, haze, hit_ground, sky};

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

fn part_colour(p: BodyPart) -> Rgb {
    match p {
        BodyPart::Skin => [0.80, 0.60, 0.48],
        BodyPart::Hair => [0.16, 0.11, 0.07],
        BodyPart::Shirt => [0.78, 0.16, 0.14],
        BodyPart::Trousers => [0.14, 0.18, 0.34],
        BodyPart::Shoes => [0.10, 0.09, 0.09],
    }
}

/// Display tone curve (a mild gamma), tabulated: one `powf` per pixel channel was a third of
/// the background cost.
static TONE: std::sync::LazyLock<[u8; 1024]> =
    std::sync::LazyLock::new(|| std::array::from_fn(|i| ((i as f32 / 1023.0).powf(1.0 / 1.15) * 255.0 + 0.5) as u8));

fn to_u8(c: Rgb) -> [u8; 3] {
    let t = &*TONE;
    c.map(|v| t[(v.clamp(0.0, 1.0) * 1023.0 + 0.5) as usize])
}

/// Renders one frame.
pub fn render(scene: &Scene, k: &Intrinsics, pose: &CameraPose, threads: usize) -> Rendered {
    let (w, h) = (k.width_px as usize, k.height_px as usize);
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![f32::INFINITY; w * h];
    let threads = threads.clamp(1, 64).min(h.max(1));
    let rows_per = h.div_ceil(threads);
    let shadow_centre = scene
        .person
        .joints_enu_m
        .first()
        .copied()
        .unwrap_or_else(Vector3::zeros);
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
    let visible = raster_person(scene, k, pose, &mut rgb, &mut depth);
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

fn pixel_ray_optical(k: &Intrinsics, u: f64, v: f64) -> Vector3<f64> {
    if k.distortion.iter().all(|d| *d == 0.0) {
        Vector3::new((u - k.cx_px) / k.fx_px, (v - k.cy_px) / k.fy_px, 1.0)
    } else {
        let r = k.unproject(&nalgebra::Vector2::new(u, v));
        r / r.z.max(1e-9)
    }
}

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
    let rows = depth.len() / w.max(1);
    let r = pose.enu_from_optical;
    let o = pose.position_enu_m;
    for row in 0..rows {
        let v = (y0 + row) as f64;
        for col in 0..w {
            // Optical ray with z = 1, so the ray parameter is the optical depth.
            let ray = pixel_ray_optical(k, col as f64, v);
            let d = r * ray;
            let idx = row * w + col;
            let c = match hit_ground(scene.terrain, &o, &d, MAX_RANGE_M) {
                Some(t) => {
                    let p = o + d * t;
                    let range = t * d.norm();
                    // Footprint: metres covered by one pixel, grazing angles stretch it.
                    let grazing = (-d.z / d.norm()).max(0.05);
                    let footprint = range / k.fx_px / grazing;
                    let dxy = (p - shadow_centre).xy();
                    // The sun is high: a soft elliptical shadow under the person.
                    let sd = (dxy.x - 0.25).powi(2) / 0.20 + (dxy.y + 0.25).powi(2) / 0.20;
                    let shadow = (1.0 - sd).clamp(0.0, 1.0) as f32;
                    depth[idx] = t as f32;
                    haze(grass(p.x, p.y, footprint, shadow), range)
                }
                None => sky(&d),
            };
            rgb[idx * 3..idx * 3 + 3].copy_from_slice(&to_u8(c));
        }
    }
}

/// Rasterises the person; returns the tight box of its visible pixels.
fn raster_person(
    scene: &Scene,
    k: &Intrinsics,
    pose: &CameraPose,
    rgb: &mut [u8],
    depth: &mut [f32],
) -> Option<PixelRect> {
    let (w, h) = (k.width_px as i64, k.height_px as i64);
    let person = scene.person;
    // Vertices in the optical frame and in pixels.
    let opt: Vec<Vector3<f64>> = person.vertices_enu_m.iter().map(|p| pose.world_to_optical(p)).collect();
    let px: Vec<Option<[f64; 2]>> = opt
        .iter()
        .map(|p| {
            if p.z > 0.05 {
                k.project(p).map(|q| [q.x, q.y])
            } else {
                None
            }
        })
        .collect();
    let mut owner = vec![false; depth.len()];
    let mut any = false;
    for (fi, f) in person.mesh.faces.iter().enumerate() {
        let [a, b, c] = f.map(|i| i as usize);
        if a >= px.len() || b >= px.len() || c >= px.len() {
            continue;
        }
        let (Some(pa), Some(pb), Some(pc)) = (px[a], px[b], px[c]) else {
            continue;
        };
        // World-space normal for shading (two-sided: face the camera).
        let (va, vb, vc) = (
            &person.vertices_enu_m[a],
            &person.vertices_enu_m[b],
            &person.vertices_enu_m[c],
        );
        let mut n = (vb - va).cross(&(vc - va));
        let nn = n.norm();
        if nn < 1e-12 {
            continue;
        }
        n /= nn;
        if n.dot(&(pose.position_enu_m - va)) < 0.0 {
            n = -n;
        }
        let lambert = n.dot(&scene.sun_enu).max(0.0) as f32;
        let sky_fill = (0.5 + 0.5 * n.z) as f32;
        let light = 0.28 + 0.62 * lambert + 0.18 * sky_fill;
        let part = person.mesh.parts.get(a).copied().unwrap_or(BodyPart::Skin);
        let base = part_colour(part);
        // A tiny per-face variation breaks up flat areas like cloth folds do.
        let var = 0.94 + 0.12 * ((fi as u64).wrapping_mul(0x9E37_79B9) % 1000) as f32 / 1000.0;
        let col = to_u8([base[0] * light * var, base[1] * light * var, base[2] * light * var]);
        let (za, zb, zc) = (opt[a].z, opt[b].z, opt[c].z);
        let area = (pb[0] - pa[0]) * (pc[1] - pa[1]) - (pb[1] - pa[1]) * (pc[0] - pa[0]);
        if area.abs() < 1e-12 {
            continue;
        }
        let min_x = pa[0].min(pb[0]).min(pc[0]).floor().max(0.0) as i64;
        let max_x = (pa[0].max(pb[0]).max(pc[0]).ceil() as i64).min(w - 1);
        let min_y = pa[1].min(pb[1]).min(pc[1]).floor().max(0.0) as i64;
        let max_y = (pa[1].max(pb[1]).max(pc[1]).ceil() as i64).min(h - 1);
        if min_x > max_x || min_y > max_y {
            continue;
        }
        for y in min_y..=max_y {
            let fy = y as f64;
            for x in min_x..=max_x {
                let fx = x as f64;
                // Barycentric weights of the pixel centre.
                let w0 = ((pb[0] - fx) * (pc[1] - fy) - (pb[1] - fy) * (pc[0] - fx)) / area;
                let w1 = ((pc[0] - fx) * (pa[1] - fy) - (pc[1] - fy) * (pa[0] - fx)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                // Perspective-correct depth: interpolate 1/z.
                let inv_z = w0 / za + w1 / zb + w2 / zc;
                let z = (1.0 / inv_z) as f32;
                let idx = (y * w + x) as usize;
                if z < depth[idx] {
                    depth[idx] = z;
                    rgb[idx * 3..idx * 3 + 3].copy_from_slice(&col);
                    owner[idx] = true;
                    any = true;
                }
            }
        }
    }
    if !any {
        return None;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for (i, o) in owner.iter().enumerate() {
        if *o {
            let (x, y) = (i as i64 % w, i as i64 / w);
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    // Pixel (x, y) covers [x − ½, x + ½] around its centre.
    Some(PixelRect {
        x_min_px: x0 as f64 - 0.5,
        y_min_px: y0 as f64 - 0.5,
        x_max_px: x1 as f64 + 0.5,
        y_max_px: y1 as f64 + 0.5,
    })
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
