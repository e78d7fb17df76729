//! One independent, seeded random stream per purpose, derived from the scenario seed.
//!
//! Streams are keyed by name and index (e.g. `("gps", 2)`), so adding a consumer never shifts
//! the numbers another consumer sees, and no global RNG exists.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

pub type StreamRng = ChaCha8Rng;

/// The stream `name`/`index` of the scenario `seed`.
pub fn stream_rng(seed: u64, name: &str, index: u64) -> StreamRng {
    let mut h = Sha256::new();
    h.update(b"aircap-hil-rng-v1");
    h.update(seed.to_le_bytes());
    h.update((name.len() as u64).to_le_bytes());
    h.update(name.as_bytes());
    h.update(index.to_le_bytes());
    ChaCha8Rng::from_seed(h.finalize().into())
}

/// A standard normal sample.
pub fn normal(rng: &mut StreamRng) -> f64 {
    use rand::Rng;
    rng.sample(rand_distr::StandardNormal)
}

/// A uniform sample in `[0, 1)`.
pub fn uniform(rng: &mut StreamRng) -> f64 {
    use rand::Rng;
    rng.random::<f64>()
}

/// First-order Gauss–Markov step: stationary standard deviation `sigma`, correlation `tau_s`.
/// Exact discretisation, so the statistics do not depend on the step size.
pub fn gauss_markov_step(x: f64, sigma: f64, tau_s: f64, dt_s: f64, rng: &mut StreamRng) -> f64 {
    let a = (-dt_s / tau_s).exp();
    a * x + sigma * (1.0 - a * a).sqrt() * normal(rng)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let a: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream_rng(1, "gps", 0), |r, _| Some(r.random()))
            .collect();
        let b: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream_rng(1, "gps", 0), |r, _| Some(r.random()))
            .collect();
        let c: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream_rng(1, "gps", 1), |r, _| Some(r.random()))
            .collect();
        let d: Vec<u64> = (0..4)
            .map(|_| 0)
            .scan(stream_rng(2, "gps", 0), |r, _| Some(r.random()))
            .collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
    }

    #[test]
    fn gauss_markov_has_the_requested_spread() {
        let mut r = stream_rng(3, "t", 0);
        let (mut x, mut sum2) = (0.0, 0.0);
        let n = 200_000;
        for _ in 0..n {
            x = gauss_markov_step(x, 0.5, 10.0, 0.1, &mut r);
            sum2 += x * x;
        }
        let sd = (sum2 / n as f64).sqrt();
        assert!((sd - 0.5).abs() < 0.05, "sd {sd}");
    }
}
