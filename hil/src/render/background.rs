//! Sky and ground shading per pixel ray: a sky gradient, a grass-textured height field with
//! multi-scale value noise (octaves fade out below the pixel footprint to avoid aliasing),
//! mowing stripes, dirt patches, the person's soft shadow, and distance haze.

use nalgebra::Vector3;

use crate::world::terrain::Terrain;

pub type Rgb = [f32; 3];

/// Integer lattice hash → [0, 1).
fn hash2(ix: i64, iy: i64, salt: u64) -> f32 {
    let mut h =
        (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ salt;
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Smooth value noise in [0, 1).
fn value_noise(x: f64, y: f64, salt: u64) -> f32 {
    let (fx, fy) = (x.floor(), y.floor());
    let (ix, iy) = (fx as i64, fy as i64);
    let (tx, ty) = ((x - fx) as f32, (y - fy) as f32);
    let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
    let a = hash2(ix, iy, salt);
    let b = hash2(ix + 1, iy, salt);
    let c = hash2(ix, iy + 1, salt);
    let d = hash2(ix + 1, iy + 1, salt);
    let top = a + (b - a) * sx;
    let bottom = c + (d - c) * sx;
    top + (bottom - top) * sy
}

fn mix(a: Rgb, b: Rgb, t: f32) -> Rgb {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

const HAZE: Rgb = [0.78, 0.82, 0.86];
const HORIZON: Rgb = [0.80, 0.86, 0.92];
const ZENITH: Rgb = [0.30, 0.50, 0.82];

pub fn sky(dir_enu: &Vector3<f64>) -> Rgb {
    let up = (dir_enu.z / dir_enu.norm()).clamp(0.0, 1.0) as f32;
    mix(HORIZON, ZENITH, up.powf(0.6))
}

/// Where a ray from `origin` along `dir` (any length) meets the terrain: the ray parameter, or
/// `None` when it does not within `max_t`.
pub fn hit_ground(terrain: &Terrain, origin: &Vector3<f64>, dir: &Vector3<f64>, max_t: f64) -> Option<f64> {
    if dir.z >= -1e-9 {
        return None;
    }
    // Fixed-point iteration on the height under the ray; converges fast for gentle slopes.
    let mut t = (origin.z - terrain.height_m(origin.x, origin.y)) / -dir.z;
    for _ in 0..3 {
        // Also catches NaN.
        if t.is_nan() || t <= 0.0 || t > max_t {
            return None;
        }
        let p = origin + dir * t;
        t = (origin.z - terrain.height_m(p.x, p.y)) / -dir.z;
    }
    (t > 0.0 && t <= max_t).then_some(t)
}

/// Ground colour at world point (x, y), seen with a pixel footprint of `footprint_m`.
pub fn grass(x: f64, y: f64, footprint_m: f64, shadow: f32) -> Rgb {
    // Octaves: 8 m, 2 m, 0.5 m, 0.12 m; each fades out once a pixel covers it.
    let mut n = 0.0f32;
    let mut wsum = 0.0f32;
    for (k, scale) in [8.0f64, 2.0, 0.5, 0.12].into_iter().enumerate() {
        let fade = ((scale / footprint_m - 1.0) / 2.0).clamp(0.0, 1.0) as f32;
        let w = [0.35f32, 0.3, 0.2, 0.15][k];
        n += w * (fade * value_noise(x / scale, y / scale, 17 + k as u64) + (1.0 - fade) * 0.5);
        wsum += w;
    }
    n /= wsum;
    let dark: Rgb = [0.16, 0.30, 0.09];
    let light: Rgb = [0.42, 0.58, 0.22];
    let mut c = mix(dark, light, n);
    // Mowing stripes, 3 m wide, running north–south.
    let stripe = if (x / 3.0).floor() as i64 % 2 == 0 { 1.06 } else { 0.94 };
    // Occasional bare patches.
    let dirt = value_noise(x / 6.0 + 100.0, y / 6.0, 5);
    if dirt > 0.78 {
        let t = ((dirt - 0.78) / 0.1).min(1.0);
        c = mix(c, [0.45, 0.38, 0.26], t * 0.8);
    }
    let s = stripe * (1.0 - 0.45 * shadow);
    [c[0] * s, c[1] * s, c[2] * s]
}

/// Apply atmospheric haze for distance `d_m`.
pub fn haze(c: Rgb, d_m: f64) -> Rgb {
    let t = (1.0 - (-d_m / 700.0).exp()) as f32;
    mix(c, HAZE, t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::TerrainConfig;

    #[test]
    fn rays_down_hit_the_ground_at_the_right_height() {
        let terrain = Terrain::new(TerrainConfig::default());
        let o = Vector3::new(3.0, -2.0, 10.0);
        let d = Vector3::new(0.3, 0.5, -1.0);
        let t = hit_ground(&terrain, &o, &d, 1e4).unwrap();
        let p = o + d * t;
        assert!((p.z - terrain.height_m(p.x, p.y)).abs() < 1e-3);
        assert!(hit_ground(&terrain, &o, &Vector3::new(1.0, 0.0, 0.1), 1e4).is_none());
    }

    #[test]
    fn colours_are_in_range_and_the_sky_is_blue() {
        for i in 0..1000 {
            let c = grass(i as f64 * 0.37, i as f64 * -0.11, 0.01 * i as f64, 0.0);
            assert!(c.iter().all(|v| (0.0..=1.0).contains(v)));
            assert!(c[1] > c[2], "grass is greener than blue");
        }
        let s = sky(&Vector3::new(0.0, 0.0, 1.0));
        assert!(s[2] > s[0]);
    }
}
