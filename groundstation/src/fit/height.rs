//! A known body height (issue 12): `λ ((h(β) − h*)/σ)²` with `h(β)` the height of the rest
//! (T-pose) mesh, top of the head to the soles. With the body's size known the images show the
//! rig's scale, so the rig-scale gauge is off while this term is on.
//!
//! `h` is piecewise linear in β (the extreme vertices can change); its derivative is taken by
//! central differences (step 1e-3), exact within a linear piece.

use aircap_body::{BodyModel, Shape};

use super::normal_equations::NormalEquations;
use super::params::{FrameState, Layout};

/// Height of the rest mesh for a shape, metres.
pub fn rest_height_m(model: &BodyModel, shape: &Shape) -> f64 {
    let v = model.shaped_vertices(shape);
    let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), p| {
        (lo.min(p.y), hi.max(p.y))
    });
    hi - lo
}

/// Adds the known-height term for the state's β.
pub fn add_known_height(
    model: &BodyModel,
    s: &FrameState,
    layout: &Layout,
    height_m: f64,
    sigma_m: f64,
    weight: f64,
    ne: &mut NormalEquations,
) {
    let ns = layout.num_shape;
    if ns == 0 || sigma_m <= 0.0 {
        return;
    }
    let h = rest_height_m(model, &s.shape);
    let step = 1e-3;
    let jac: Vec<f64> = (0..ns)
        .map(|k| {
            let mut plus = s.shape.clone();
            let mut minus = s.shape.clone();
            plus.0[k] += step;
            minus.0[k] -= step;
            (rest_height_m(model, &plus) - rest_height_m(model, &minus)) / (2.0 * step * sigma_m)
        })
        .collect();
    let cols: Vec<usize> = (0..ns).map(|k| layout.shape() + k).collect();
    ne.add_quadratic(&cols, &jac, (h - height_m) / sigma_m, weight);
}
