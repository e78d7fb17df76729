//! Sky and ground shading per pixel ray: a sky gradient, a grass-textured height field with
//! multi-scale value noise (octaves fade out below the pixel footprint to avoid aliasing),
//! mowing stripes, dirt patches, the person's soft shadow, and distance haze.

use std::sync::LazyLock;

use nalgebra::Vector3;

use super::noise::{DIRT, GRASS_OCTAVES, floor_i64};
use crate::world::terrain::Terrain;

pub type Rgb = [f32; 3];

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

const SKY_STEPS: usize = 1024;
/// The sky gradient tabulated over the ray's elevation sine: `powf` per sky pixel was costly.
static SKY_TABLE: LazyLock<[Rgb; SKY_STEPS]> = LazyLock::new(|| {
    std::array::from_fn(|i| {
        sky(&Vector3::new(
            (1.0 - (i as f64 / 1023.0).powi(2)).sqrt(),
            0.0,
            i as f64 / 1023.0,
        ))
    })
});

/// `sky` through a table (to 1/1023 of the elevation sine).
#[inline]
pub fn sky_fast(dir_enu: &Vector3<f64>) -> Rgb {
    let up = (dir_enu.z / dir_enu.norm()).clamp(0.0, 1.0);
    // NaN casts to index 0.
    SKY_TABLE[((up * (SKY_STEPS - 1) as f64 + 0.5) as usize).min(SKY_STEPS - 1)]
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

const OCTAVE_SCALES_M: [f64; 4] = [8.0, 2.0, 0.5, 0.12];
const OCTAVE_INV_SCALES_PER_M: [f64; 4] = [1.0 / 8.0, 1.0 / 2.0, 1.0 / 0.5, 1.0 / 0.12];
const OCTAVE_WEIGHTS: [f32; 4] = [0.35, 0.3, 0.2, 0.15];
const DIRT_SCALE_M: f64 = 6.0;
const DIRT_INV_SCALE_PER_M: f64 = 1.0 / DIRT_SCALE_M;

/// Ground colour at world point (x, y), seen with a pixel footprint of `footprint_m`.
pub fn grass(x: f64, y: f64, footprint_m: f64, shadow: f32) -> Rgb {
    grass_per_footprint(x, y, 1.0 / footprint_m, shadow, f64::INFINITY, [0.0; 3])
}

/// The slowly varying noise layers (the 8 m and 2 m octaves, the 6 m dirt patches) at (x, y):
/// sampled on the grid nodes and interpolated per pixel where that is exact enough.
#[inline]
pub fn coarse_noise(x: f64, y: f64) -> [f32; 3] {
    let o = &*GRASS_OCTAVES;
    [
        o[0].sample(x * OCTAVE_INV_SCALES_PER_M[0], y * OCTAVE_INV_SCALES_PER_M[0]),
        o[1].sample(x * OCTAVE_INV_SCALES_PER_M[1], y * OCTAVE_INV_SCALES_PER_M[1]),
        DIRT.sample(x * DIRT_INV_SCALE_PER_M + 100.0, y * DIRT_INV_SCALE_PER_M),
    ]
}

/// A noise layer of scale s may be interpolated over a grid cell covering less than s / 8 of
/// ground: value noise is smooth, so the error is then below 1 % of the layer's contrast.
const INTERP_MAX_EXTENT_PER_SCALE: f64 = 1.0 / 8.0;

/// `grass` given 1 / footprint (saves the divisions per pixel), the ground extent of the grid
/// cell around the pixel and `coarse_noise` interpolated from the cell's corners.
#[inline]
pub fn grass_per_footprint(
    x: f64,
    y: f64,
    inv_footprint_per_m: f64,
    shadow: f32,
    cell_extent_m: f64,
    coarse: [f32; 3],
) -> Rgb {
    // Each octave fades out once a pixel covers it (towards its mean, 0.5); a fully faded
    // octave is not sampled at all.
    let octaves = &*GRASS_OCTAVES;
    let interp_below = cell_extent_m * (1.0 / INTERP_MAX_EXTENT_PER_SCALE);
    let mut n = 0.0f32;
    for k in 0..4 {
        let scale = OCTAVE_SCALES_M[k];
        let fade = ((scale * inv_footprint_per_m - 1.0) * 0.5).clamp(0.0, 1.0) as f32;
        let v = if fade > 0.0 {
            let raw = if k < 2 && scale > interp_below {
                coarse[k]
            } else {
                let inv = OCTAVE_INV_SCALES_PER_M[k];
                octaves[k].sample(x * inv, y * inv)
            };
            fade * raw + (1.0 - fade) * 0.5
        } else {
            0.5
        };
        n += OCTAVE_WEIGHTS[k] * v;
    }
    // The weights sum to 1.
    let dark: Rgb = [0.16, 0.30, 0.09];
    let light: Rgb = [0.42, 0.58, 0.22];
    let mut c = mix(dark, light, n);
    // Mowing stripes, 3 m wide, running north–south.
    let stripe = if floor_i64(x * (1.0 / 3.0)) % 2 == 0 {
        1.06
    } else {
        0.94
    };
    // Occasional bare patches.
    let dirt = if DIRT_SCALE_M > interp_below {
        coarse[2]
    } else {
        DIRT.sample(x * DIRT_INV_SCALE_PER_M + 100.0, y * DIRT_INV_SCALE_PER_M)
    };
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

const HAZE_STEP_M: f64 = 2.0;
const HAZE_STEPS: usize = 4096;
/// The haze blend per 2 m of distance (an `exp` per pixel was 6 % of the frame); past the
/// table (8 km) it is 1 to within 1e-5.
static HAZE_TABLE: LazyLock<Box<[f32]>> = LazyLock::new(|| {
    (0..HAZE_STEPS)
        .map(|i| (1.0 - (-(i as f64 * HAZE_STEP_M) / 700.0).exp()) as f32)
        .collect()
});

/// `haze` through a table (to 1 m of distance).
#[inline]
pub fn haze_fast(c: Rgb, d_m: f64) -> Rgb {
    // NaN casts to index 0.
    let i = ((d_m * (1.0 / HAZE_STEP_M) + 0.5) as usize).min(HAZE_STEPS - 1);
    mix(c, HAZE, HAZE_TABLE[i])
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

    #[test]
    fn interpolated_coarse_noise_matches_sampling() {
        // A 0.1 m cell: bilinear interpolation of the corners' coarse noise against sampling.
        let (x0, y0, e) = (12.34, -5.6, 0.1);
        let c = [(0.0, 0.0), (e, 0.0), (0.0, e), (e, e)].map(|(dx, dy)| coarse_noise(x0 + dx, y0 + dy));
        for (fx, fy) in [(0.3f32, 0.6f32), (0.5, 0.5), (0.9, 0.1)] {
            let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
            let mut interp = [0.0; 3];
            for ch in 0..3 {
                interp[ch] = lerp(lerp(c[0][ch], c[1][ch], fx), lerp(c[2][ch], c[3][ch], fx), fy);
            }
            let (x, y) = (x0 + fx as f64 * e, y0 + fy as f64 * e);
            let exact = grass_per_footprint(x, y, 100.0, 0.0, f64::INFINITY, [0.0; 3]);
            let fast = grass_per_footprint(x, y, 100.0, 0.0, e, interp);
            for ch in 0..3 {
                assert!((exact[ch] - fast[ch]).abs() < 0.003, "{exact:?} vs {fast:?}");
            }
        }
    }

    #[test]
    fn the_haze_table_matches_the_exponential() {
        let c = [0.2, 0.5, 0.1];
        for i in 0..300 {
            let d = i as f64 * 37.3;
            let (a, b) = (haze(c, d), haze_fast(c, d));
            for ch in 0..3 {
                assert!((a[ch] - b[ch]).abs() < 0.002, "{d} m: {a:?} vs {b:?}");
            }
        }
        assert!(haze_fast(c, 1e9)[2] > 0.85);
    }

    #[test]
    fn the_sky_table_matches_the_gradient() {
        for i in 0..200 {
            let d = Vector3::new(1.0, 0.3, i as f64 * 0.05 - 2.0);
            let (a, b) = (sky(&d), sky_fast(&d));
            for ch in 0..3 {
                assert!((a[ch] - b[ch]).abs() < 0.02, "{d:?}: {a:?} vs {b:?}");
            }
        }
    }
}
