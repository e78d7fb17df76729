//! The ground: a smooth height field (a tilted plane with rolling hills), world ENU metres.

use crate::scenario::TerrainConfig;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Terrain {
    cfg: TerrainConfig,
}

impl Terrain {
    pub fn new(cfg: TerrainConfig) -> Self {
        Terrain { cfg }
    }

    /// Ground height (ENU z) at (x east, y north).
    pub fn height_m(&self, x_m: f64, y_m: f64) -> f64 {
        let c = &self.cfg;
        let k = std::f64::consts::TAU / c.hill_wavelength_m;
        // Two incommensurate waves so the hills do not look like a grid.
        let hills = 0.6 * (k * x_m).sin() * (0.8 * k * y_m).cos() + 0.4 * (1.7 * k * (x_m + 0.6 * y_m) + 1.3).sin();
        c.slope_east * x_m + c.slope_north * y_m + c.hill_amplitude_m * hills
    }

    /// Upward unit normal at (x, y).
    pub fn normal(&self, x_m: f64, y_m: f64) -> [f64; 3] {
        let h = 0.05;
        let dx = (self.height_m(x_m + h, y_m) - self.height_m(x_m - h, y_m)) / (2.0 * h);
        let dy = (self.height_m(x_m, y_m + h) - self.height_m(x_m, y_m - h)) / (2.0 * h);
        let n = (dx * dx + dy * dy + 1.0).sqrt();
        [-dx / n, -dy / n, 1.0 / n]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slope_and_hills_are_bounded() {
        let t = Terrain::new(TerrainConfig {
            slope_east: 0.1,
            slope_north: 0.0,
            hill_amplitude_m: 0.0,
            hill_wavelength_m: 10.0,
        });
        assert!((t.height_m(10.0, 3.0) - 1.0).abs() < 1e-12);
        let n = t.normal(0.0, 0.0);
        assert!(n[0] < 0.0 && n[2] > 0.99);
        let hilly = Terrain::new(TerrainConfig {
            hill_amplitude_m: 0.5,
            ..TerrainConfig::default()
        });
        for i in 0..100 {
            let x = i as f64 * 3.7 - 150.0;
            let flat = TerrainConfig::default().slope_east * x + TerrainConfig::default().slope_north * x;
            assert!((hilly.height_m(x, x) - flat).abs() <= 0.5 + 1e-9);
        }
    }
}
