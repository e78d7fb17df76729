//! The person's skinned mesh, rasterised over the background with a z-buffer (perspective-
//! correct depth), flat-shaded per triangle under a sun with ambient light, coloured by body
//! part (skin, hair, shirt, trousers, shoes).

use aircap_body::BodyPart;
use aircap_protocol::camera::Intrinsics;
use aircap_protocol::frames::CameraPose;
use aircap_protocol::messages::PixelRect;

use super::{Rgb, Scene, to_u8};

fn part_colour(p: BodyPart) -> Rgb {
    match p {
        BodyPart::Skin => [0.80, 0.60, 0.48],
        BodyPart::Hair => [0.16, 0.11, 0.07],
        BodyPart::Shirt => [0.78, 0.16, 0.14],
        BodyPart::Trousers => [0.14, 0.18, 0.34],
        BodyPart::Shoes => [0.10, 0.09, 0.09],
    }
}

/// Rasterises the person; returns the tight box of its visible pixels.
///
/// The background is drawn first and never overwrites the person, so every pixel the person
/// wins is visible in the final image: the box is tracked while drawing.
pub fn raster_person(
    scene: &Scene,
    k: &Intrinsics,
    pose: &CameraPose,
    rgb: &mut [u8],
    depth: &mut [f32],
) -> Option<PixelRect> {
    let (w, h) = (k.width_px as i64, k.height_px as i64);
    let person = scene.person;
    // Vertices in pixels with their optical depth; `None` behind (or too close to) the camera.
    let px: Vec<Option<[f64; 3]>> = person
        .vertices_enu_m
        .iter()
        .map(|p| {
            let o = pose.world_to_optical(p);
            if o.z > 0.05 {
                k.project(&o).map(|q| [q.x, q.y, o.z])
            } else {
                None
            }
        })
        .collect();
    let (mut x0, mut y0, mut x1, mut y1) = (i64::MAX, i64::MAX, i64::MIN, i64::MIN);
    for (fi, f) in person.mesh.faces.iter().enumerate() {
        let [a, b, c] = f.map(|i| i as usize);
        let (Some(Some(pa)), Some(Some(pb)), Some(Some(pc))) = (px.get(a), px.get(b), px.get(c)) else {
            continue;
        };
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
        // Barycentric weights are affine in the pixel: w(x + 1) = w(x) + dw/dx.
        let inv_area = 1.0 / area;
        let (dw0, dw1) = ((pb[1] - pc[1]) * inv_area, (pc[1] - pa[1]) * inv_area);
        let (iza, izb, izc) = (1.0 / pa[2], 1.0 / pb[2], 1.0 / pc[2]);
        for y in min_y..=max_y {
            let fy = y as f64;
            let fx = min_x as f64;
            let mut w0 = ((pb[0] - fx) * (pc[1] - fy) - (pb[1] - fy) * (pc[0] - fx)) * inv_area;
            let mut w1 = ((pc[0] - fx) * (pa[1] - fy) - (pc[1] - fy) * (pa[0] - fx)) * inv_area;
            let row = (y * w) as usize;
            for x in min_x..=max_x {
                let w2 = 1.0 - w0 - w1;
                if w0 >= 0.0 && w1 >= 0.0 && w2 >= 0.0 {
                    // Perspective-correct depth: interpolate 1/z.
                    let z = (1.0 / (w0 * iza + w1 * izb + w2 * izc)) as f32;
                    let idx = row + x as usize;
                    if z < depth[idx] {
                        depth[idx] = z;
                        rgb[idx * 3..idx * 3 + 3].copy_from_slice(&col);
                        x0 = x0.min(x);
                        x1 = x1.max(x);
                        y0 = y0.min(y);
                        y1 = y1.max(y);
                    }
                }
                w0 += dw0;
                w1 += dw1;
            }
        }
    }
    // Pixel (x, y) covers [x − ½, x + ½] around its centre.
    (x0 <= x1).then_some(PixelRect {
        x_min_px: x0 as f64 - 0.5,
        y_min_px: y0 as f64 - 0.5,
        x_max_px: x1 as f64 + 0.5,
        y_max_px: y1 as f64 + 0.5,
    })
}
