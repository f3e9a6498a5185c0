//! Cue formulas: what makes a sample more or less opaque, or changes its colour. The
//! Rust mirrors of the `cue_*` and `colour_*` functions in `effects.wgsl`. Equation
//! numbers are the thesis's (`shared/reference/thesis.txt`); deviations are in
//! `docs/effects.md`.
//!
//! Every function returns values in [0, 1] (colours per component) and never NaN.

use glam::DVec3;

use super::ops::{probsum, unit};

/// `x^e` with the conventions the shaders use: `e = 0` gives 1 (so `0⁰ = 1`, as IEEE
/// `pow` and Rust's `powf` define it), otherwise `x ≤ 0` gives 0 (WGSL's `pow` is
/// undefined there).
pub fn pow0(x: f64, e: f64) -> f64 {
    if e == 0.0 {
        1.0
    } else if x > 0.0 {
        x.powf(e)
    } else {
        0.0
    }
}

/// A pixel's four neighbours in the same layer (left, right, up, down). A neighbour
/// outside the image is the pixel itself (clamp to edge); a neighbour with no sample in
/// this layer (a hole) has the pixel's own normal and the far depth 1, the value of an
/// empty depth buffer, as in the thesis's implementation.
#[derive(Clone, Copy, Debug)]
pub struct Neighbours {
    pub normal: [DVec3; 4],
    pub depth: [f64; 4],
}

/// Eq. 2.7: `min((Σ |n_x − n_i|) / 2, 1)` over the four neighbours' unit normals.
pub fn curvature_normals(n: DVec3, nb: &Neighbours) -> f64 {
    let sum: f64 = nb.normal.iter().map(|m| (n - *m).length()).sum();
    unit(sum / 2.0)
}

/// Eq. 2.8: `min(gain · |4 x_d − a_d − b_d − c_d − d_d|, 1)`; the thesis uses gain 10.
pub fn curvature_depth(d: f64, nb: &Neighbours, gain: f64) -> f64 {
    let lap = 4.0 * d - nb.depth.iter().sum::<f64>();
    unit(gain * lap.abs())
}

/// The shape measure of "curvature": eq. 2.7 and eq. 2.8 by probabilistic sum.
pub fn curvature(n: DVec3, d: f64, nb: &Neighbours, depth_gain: f64) -> f64 {
    probsum(curvature_normals(n, nb), curvature_depth(d, nb, depth_gain))
}

/// Eq. 2.6: `1 − |n · l|`, the shape measure from one light's intensity.
pub fn light_shape(n: DVec3, l: DVec3) -> f64 {
    unit(1.0 - n.dot(l).abs())
}

/// Listing 2.3: the three-point rig's intensities, key light preferred
/// (0.55 key + 0.2 fill + 0.15 rim; at most 0.9).
pub fn three_point_shape(n: DVec3, key: DVec3, fill: DVec3, rim: DVec3) -> f64 {
    unit(0.55 * light_shape(n, key) + 0.2 * light_shape(n, fill) + 0.15 * light_shape(n, rim))
}

/// Shape power sP: `measure^sP` (sP = 0 gives 1: no modulation, opaque).
pub fn shape_power(measure: f64, s_power: f64) -> f64 {
    unit(pow0(unit(measure), s_power))
}

/// Distance to the next sample as the depth cues read it: a missing next sample (−1)
/// counts as 0 (thesis 2.1.1: "setting it to 0"), a negative one is clamped to 0.
pub fn next_or_zero(next: f64) -> f64 {
    if next > 0.0 { next.min(1.0) } else { 0.0 }
}

/// Eq. 2.1, linear and clamped: `min(1, dP · distance)`.
pub fn distance_linear(next: f64, d_power: f64) -> f64 {
    unit(d_power * next_or_zero(next))
}

/// Eq. 2.3, exponential fog: `max(1 − exp(−dP · distance), 0)`.
pub fn fog(next: f64, d_power: f64) -> f64 {
    // dP ≥ 0 and distance ≥ 0, so the exponent is ≤ 0 and exp never overflows; a huge
    // product underflows exp to 0 and the cue to 1.
    unit(1.0 - (-(d_power * next_or_zero(next))).exp())
}

/// Eq. 2.9–2.10, Bruckner's context-preserving opacity:
/// `importance^((dP · |n·l| · (1 − depth) · (1 − accumulated))^sP)`.
///
/// The exponent `base^sP` can exceed any float (dP = 1000, sP = 100), and then
/// `importance^∞` is `0^∞` or `1^∞`: so `importance ≥ 1` gives 1 before any power,
/// and an exponent above e^80 (where every importance below 1 − 1e-30 gives 0 already)
/// gives 0. Everything is decided on the inputs, before an operation could overflow.
pub fn bruckner(importance: f64, n: DVec3, l: DVec3, depth: f64, accumulated: f64, d_power: f64, s_power: f64) -> f64 {
    let importance = unit(importance);
    if importance >= 1.0 {
        return 1.0;
    }
    let base = d_power * n.dot(l).abs() * (1.0 - unit(depth)) * (1.0 - unit(accumulated));
    let exponent = if base > 0.0 && s_power != 0.0 {
        // ln(base^sP), compared before exponentiating.
        let log_exponent = s_power * base.ln();
        if log_exponent > BRUCKNER_MAX_LOG_EXPONENT {
            return 0.0;
        }
        log_exponent.exp()
    } else {
        pow0(base.max(0.0), s_power)
    };
    unit(pow0(importance, exponent))
}

/// ln of the largest exponent Bruckner's formula evaluates (e^80 ≈ 5.5e34 fits f32).
pub const BRUCKNER_MAX_LOG_EXPONENT: f64 = 80.0;

/// How strongly a sample is an edge: 0 below the curvature threshold, rising linearly
/// to 1 at curvature 1.
pub fn edge_factor(curv: f64, threshold: f64) -> f64 {
    if !(threshold < 1.0) {
        return 0.0;
    }
    unit((unit(curv) - threshold) / (1.0 - threshold))
}

/// Chromadepth-style colour (after eq. 2.4): the warm-to-cool ramp over normalised
/// depth, `mix(near, far, z)`, plus eq. 2.4's distance and curvature terms with weights.
pub fn chromadepth(near: DVec3, far: DVec3, z: f64, next: f64, curv: f64, w_distance: f64, w_curvature: f64) -> DVec3 {
    let z = unit(z);
    let c =
        near * (1.0 - z) + far * z + far * (w_distance * next_or_zero(next)) - DVec3::splat(w_curvature * unit(curv));
    c.clamp(DVec3::ZERO, DVec3::ONE)
}

/// Importance colouring ("attention"): unimportant samples fade to their grey (Rec. 709
/// luma), important ones keep their colour.
pub fn attention(colour: DVec3, importance: f64) -> DVec3 {
    let grey = DVec3::splat(colour.dot(DVec3::new(0.2126, 0.7152, 0.0722)));
    (grey + (colour - grey) * unit(importance)).clamp(DVec3::ZERO, DVec3::ONE)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn flat(n: DVec3, d: f64) -> Neighbours {
        Neighbours {
            normal: [n; 4],
            depth: [d; 4],
        }
    }

    #[test]
    fn a_flat_layer_has_no_curvature_and_a_hole_is_a_silhouette() {
        let n = DVec3::Z;
        assert_eq!(curvature(n, 0.5, &flat(n, 0.5), 10.0), 0.0);
        let mut hole = flat(n, 0.5);
        hole.depth[0] = 1.0;
        assert_eq!(curvature_depth(0.5, &hole, 10.0), 1.0);
        // Perpendicular neighbours: each |n − m| = √2; the sum 4√2 / 2 clamps to 1.
        let side = Neighbours {
            normal: [DVec3::X; 4],
            depth: [0.5; 4],
        };
        assert_eq!(curvature_normals(n, &side), 1.0);
    }

    #[test]
    fn pow0_conventions() {
        assert_eq!(pow0(0.0, 0.0), 1.0);
        assert_eq!(pow0(0.0, 2.0), 0.0);
        assert_eq!(pow0(-1.0, 0.5), 0.0);
        assert_eq!(shape_power(0.0, 0.0), 1.0, "sP = 0: no modulation");
        assert_eq!(shape_power(0.0, 0.25), 0.0);
    }

    #[test]
    fn depth_cues_at_their_edges() {
        assert_eq!(fog(-1.0, 25.0), 0.0, "no next sample");
        assert_eq!(fog(0.5, 0.0), 0.0, "dP = 0");
        assert_eq!(fog(0.5, 1e30), 1.0, "exp underflows, no overflow");
        assert_eq!(fog(f64::NAN, 5.0), 0.0);
        assert_eq!(distance_linear(0.2, 10.0), 1.0, "clamped");
        assert!((distance_linear(0.02, 10.0) - 0.2).abs() < 1e-12);
        assert_eq!(distance_linear(-0.3, 10.0), 0.0);
    }

    #[test]
    fn bruckner_at_its_edges() {
        let (n, l) = (DVec3::Z, DVec3::Z);
        assert_eq!(bruckner(0.0, n, l, 0.5, 0.0, 0.0, 2.5), 1.0, "exponent 0: 0⁰ = 1");
        assert_eq!(bruckner(0.0, n, l, 0.5, 0.0, 2.0, 2.5), 0.0);
        assert_eq!(bruckner(1.0, n, l, 0.5, 0.0, 2.0, 2.5), 1.0);
        assert_eq!(
            bruckner(0.5, n, l, 1.0, 0.0, 2.0, 2.5),
            1.0,
            "at the far plane the exponent is 0"
        );
        assert_eq!(
            bruckner(0.5, n, l, 0.5, 1.0, 2.0, 2.5),
            1.0,
            "behind an opaque front: exponent 0"
        );
        assert!(
            bruckner(0.5, n, DVec3::X, 0.5, 0.0, 2.0, 0.0) == 0.5,
            "sP = 0 makes the exponent 1"
        );
        assert_eq!(bruckner(0.5, n, l, 0.0, 0.0, 1000.0, 100.0), 0.0, "huge exponent");
        assert_eq!(bruckner(1.0, n, l, 0.0, 0.0, 1000.0, 100.0), 1.0, "1^∞ is 1, not NaN");
        assert_eq!(bruckner(0.0, n, l, 0.0, 0.0, 1000.0, 100.0), 0.0);
        assert!(
            bruckner(0.999, n, l, 0.0, 0.0, 1.5, 1.0) > 0.99,
            "moderate exponents are exact"
        );
    }

    #[test]
    fn edges_and_colour_modes_stay_in_range() {
        assert_eq!(edge_factor(0.9, 1.0), 0.0);
        assert_eq!(edge_factor(0.5, 0.5), 0.0);
        assert_eq!(edge_factor(1.0, 0.5), 1.0);
        let c = chromadepth(
            DVec3::new(1.0, 0.9, 0.1),
            DVec3::new(0.1, 0.2, 1.0),
            0.0,
            -1.0,
            0.0,
            1.0,
            1.0,
        );
        assert_eq!(c, DVec3::new(1.0, 0.9, 0.1));
        assert_eq!(attention(DVec3::new(1.0, 0.0, 0.0), 1.0), DVec3::new(1.0, 0.0, 0.0));
        let g = attention(DVec3::new(1.0, 0.0, 0.0), 0.0);
        assert!((g.x - g.y).abs() < 1e-15 && (g.y - g.z).abs() < 1e-15);
    }

    fn unit_vec() -> impl Strategy<Value = DVec3> {
        (-1.0..1.0f64, -1.0..1.0f64, -1.0..1.0f64)
            .prop_map(|(x, y, z)| DVec3::new(x, y, z).try_normalize().unwrap_or(DVec3::Z))
    }

    proptest! {
        #[test]
        fn every_cue_is_in_the_unit_interval(
            n in unit_vec(), m in unit_vec(), l in unit_vec(),
            d in 0.0..=1.0f64, nd in prop::array::uniform4(0.0..=1.0f64),
            next in -1.0..1.0f64, acc in 0.0..=1.0f64, imp in 0.0..=1.0f64,
            sp in 0.0..100.0f64, dp in 0.0..1000.0f64, gain in 0.0..100.0f64,
        ) {
            let nb = Neighbours { normal: [m, n, m, l], depth: nd };
            for v in [
                curvature(n, d, &nb, gain),
                light_shape(n, l),
                three_point_shape(n, l, m, -l),
                shape_power(curvature(n, d, &nb, gain), sp),
                distance_linear(next, dp),
                fog(next, dp),
                bruckner(imp, n, l, d, acc, dp, sp),
                edge_factor(curvature(n, d, &nb, gain), d),
            ] {
                prop_assert!((0.0..=1.0).contains(&v), "{v}");
            }
        }
    }
}
