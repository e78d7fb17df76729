//! Geman–McClure robust penalty `ρ(e) = e² / (e² + σ²)` (bounded by 1), as in the paper.
//!
//! The solver uses iteratively reweighted least squares: at the current residual the penalty is
//! replaced by `w·e²` with `w = ρ'(e²) = σ² / (e² + σ²)²`, whose gradient equals the true one.

/// ρ(e) for a squared residual `e2`.
pub fn geman_mcclure(e2: f64, sigma: f64) -> f64 {
    let s2 = sigma * sigma;
    e2 / (e2 + s2)
}

/// dρ/d(e²) at a squared residual `e2` (the IRLS weight).
pub fn geman_mcclure_weight(e2: f64, sigma: f64) -> f64 {
    let s2 = sigma * sigma;
    let d = e2 + s2;
    s2 / (d * d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_and_weight_is_the_derivative() {
        assert_eq!(geman_mcclure(0.0, 40.0), 0.0);
        assert!(geman_mcclure(1e9, 40.0) < 1.0 && geman_mcclure(1e9, 40.0) > 0.99);
        assert!((geman_mcclure(1600.0, 40.0) - 0.5).abs() < 1e-12);
        let (e2, h) = (900.0, 1e-3);
        let num = (geman_mcclure(e2 + h, 40.0) - geman_mcclure(e2 - h, 40.0)) / (2.0 * h);
        assert!((num - geman_mcclure_weight(e2, 40.0)).abs() < 1e-12);
        // Outliers get (much) less weight than inliers.
        assert!(geman_mcclure_weight(200.0 * 200.0, 40.0) < 0.01 * geman_mcclure_weight(4.0, 40.0));
    }
}
