//! Surface shading, the Rust mirror of `shade_colour` in `gpu/shade.wgsl`.
//!
//! Both renderers call the same formula on the same inputs (view-space normal, the
//! direction to the eye, the lights), so their colours agree to float precision.
//! Shading is two-sided: a surface seen from behind is lit as if its normal faced
//! the viewer, since transparent objects show their inner faces.

use glam::DVec3;

use crate::scene::Light;
use crate::spec::{ShadingModel, ShadingSpec};

/// Colour of a surface point with base colour `base`, unit normal `normal` (as
/// modelled, either side) and unit vector `to_eye`. Every component is in [0, 1].
pub fn shade(base: [f64; 3], normal: DVec3, to_eye: DVec3, lights: &[Light], s: &ShadingSpec) -> [f64; 3] {
    if s.model == ShadingModel::Unlit {
        return base.map(|c| c.clamp(0.0, 1.0));
    }
    let n = if normal.dot(to_eye) < 0.0 { -normal } else { normal };
    let mut diffuse = DVec3::ZERO;
    let mut specular = DVec3::ZERO;
    for l in lights {
        let dir = DVec3::from(l.direction);
        let radiance = DVec3::from(l.radiance);
        diffuse += radiance * n.dot(dir).max(0.0);
        if s.model == ShadingModel::Phong {
            // The half vector vanishes when the light sits exactly behind the surface
            // opposite the eye; then there is no highlight (and no NaN).
            let h = (dir + to_eye).normalize_or_zero();
            specular += radiance * positive_pow(n.dot(h), s.shininess);
        }
    }
    let b = DVec3::from(base);
    let c = b * (s.ambient + s.diffuse * diffuse) + s.specular * specular;
    [c.x, c.y, c.z].map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 })
}

/// `x^e` for `x > 0`, else 0. WGSL leaves `pow(x, e)` undefined for `x <= 0`, so the
/// shader uses the same guard; with `e >= 1` (validated) this is continuous at 0.
pub fn positive_pow(x: f64, e: f64) -> f64 {
    if x > 0.0 { x.powf(e) } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn light(d: [f64; 3]) -> Light {
        Light {
            direction: DVec3::from(d).normalize().into(),
            radiance: [1.0; 3],
        }
    }

    #[test]
    fn back_faces_are_lit_like_front_faces() {
        let s = ShadingSpec::default();
        let l = [light([0.0, 0.0, 1.0])];
        let front = shade([0.5; 3], DVec3::Z, DVec3::Z, &l, &s);
        let back = shade([0.5; 3], -DVec3::Z, DVec3::Z, &l, &s);
        assert_eq!(front, back);
    }

    #[test]
    fn light_exactly_opposite_the_eye_gives_no_nan() {
        let s = ShadingSpec::default();
        let c = shade([0.5; 3], DVec3::X, DVec3::Z, &[light([0.0, 0.0, -1.0])], &s);
        assert!(c.iter().all(|v| v.is_finite()));
        assert_eq!(c, [0.5 * s.ambient; 3]);
    }

    #[test]
    fn grazing_light_and_view_stay_in_range() {
        let s = ShadingSpec {
            shininess: 1.0,
            ..Default::default()
        };
        for d in [[1.0, 0.0, 1e-12], [1.0, 0.0, 0.0], [0.0, 1.0, -1e-300]] {
            let c = shade([1.0; 3], DVec3::Z, DVec3::X, &[light(d)], &s);
            assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "{c:?}");
        }
    }

    #[test]
    fn unlit_and_lambert_and_strong_lights_are_clamped() {
        let mut s = ShadingSpec {
            model: ShadingModel::Unlit,
            ..Default::default()
        };
        assert_eq!(shade([0.2, 0.4, 0.6], DVec3::Z, DVec3::Z, &[], &s), [0.2, 0.4, 0.6]);
        s.model = ShadingModel::Lambert;
        let strong = Light {
            direction: [0.0, 0.0, 1.0],
            radiance: [100.0; 3],
        };
        assert_eq!(shade([0.5; 3], DVec3::Z, DVec3::Z, &[strong], &s), [1.0; 3]);
    }

    #[test]
    fn positive_pow_is_zero_at_and_below_zero() {
        assert_eq!(positive_pow(0.0, 1.0), 0.0);
        assert_eq!(positive_pow(-0.5, 32.0), 0.0);
        assert_eq!(positive_pow(1.0, 4096.0), 1.0);
        assert!((positive_pow(0.5, 2.0) - 0.25).abs() < 1e-15);
    }
}
