//! Value noise on precomputed, tiling lattices: four table loads per sample instead of four
//! integer hashes. Each lattice is 256 × 256 cells (period 256 cells: 31 m for the finest
//! 0.12 m grass octave, hidden under the coarser octaves). Fixed salts, so deterministic.

use std::sync::LazyLock;

const SIZE: usize = 256;
const MASK: i64 = SIZE as i64 - 1;

/// Integer lattice hash → [0, 1).
fn hash2(ix: i64, iy: i64, salt: u64) -> f32 {
    let mut h =
        (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ salt;
    h ^= h >> 31;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 29;
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// `x.floor()` as an integer without the libm call (baseline x86-64 has no `roundsd`); `as`
/// saturates, NaN gives 0.
#[inline]
pub fn floor_i64(x: f64) -> i64 {
    let i = x as i64;
    i - ((i as f64) > x) as i64
}

pub struct NoiseLattice {
    values: Box<[f32]>,
}

impl NoiseLattice {
    pub fn new(salt: u64) -> Self {
        let mut values = vec![0.0f32; SIZE * SIZE].into_boxed_slice();
        for iy in 0..SIZE {
            for ix in 0..SIZE {
                values[iy * SIZE + ix] = hash2(ix as i64, iy as i64, salt);
            }
        }
        NoiseLattice { values }
    }

    /// Smooth value noise in [0, 1) at lattice coordinates (x, y).
    #[inline]
    pub fn sample(&self, x: f64, y: f64) -> f32 {
        let (fx, fy) = (floor_i64(x), floor_i64(y));
        let (tx, ty) = ((x - fx as f64) as f32, (y - fy as f64) as f32);
        // The mask keeps any index (also from saturated huge/NaN input) in range.
        let (ix, iy) = ((fx & MASK) as usize, (fy & MASK) as usize);
        let (ix1, iy1) = ((ix + 1) & MASK as usize, (iy + 1) & MASK as usize);
        let (r0, r1) = (iy * SIZE, iy1 * SIZE);
        let v = &self.values;
        let (a, b, c, d) = (v[r0 + ix], v[r0 + ix1], v[r1 + ix], v[r1 + ix1]);
        let (sx, sy) = (tx * tx * (3.0 - 2.0 * tx), ty * ty * (3.0 - 2.0 * ty));
        let top = a + (b - a) * sx;
        let bottom = c + (d - c) * sx;
        top + (bottom - top) * sy
    }
}

/// The grass octaves (8 m, 2 m, 0.5 m, 0.12 m) and the dirt patches, one lattice each.
pub static GRASS_OCTAVES: LazyLock<[NoiseLattice; 4]> =
    LazyLock::new(|| std::array::from_fn(|k| NoiseLattice::new(17 + k as u64)));
pub static DIRT: LazyLock<NoiseLattice> = LazyLock::new(|| NoiseLattice::new(5));

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_continuous_in_range_and_tiles() {
        let n = NoiseLattice::new(3);
        let mut prev = n.sample(-3.0, 7.25);
        for i in 1..2000 {
            let x = -3.0 + i as f64 * 0.01;
            let v = n.sample(x, 7.25);
            assert!((0.0..1.0).contains(&v));
            assert!((v - prev).abs() < 0.05, "jump at x = {x}");
            prev = v;
        }
        assert_eq!(n.sample(1.3, 2.7), n.sample(1.3 + 256.0, 2.7 - 512.0));
        for x in [-2.5, -2.0, -0.1, 0.0, 0.7, 3.0, 1e6 + 0.5] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
        assert_ne!(n.sample(0.5, 0.5), NoiseLattice::new(4).sample(0.5, 0.5));
        // Bad coordinates give a bad value, never an out-of-bounds index.
        let _ = n.sample(f64::NAN, 1e300);
    }
}
