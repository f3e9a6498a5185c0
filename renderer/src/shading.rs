//! Surface shading, the Rust mirror of the shading functions in
//! `effects/effects.wgsl` and the light loops of `gpu/shade.wgsl`.
//!
//! Both renderers call the same formula on the same inputs (view-space normal, the
//! direction to the eye, the lights), so their colours agree to float precision.
//! Shading is two-sided: a surface seen from behind is lit as if its normal faced
//! the viewer, since transparent objects show their inner faces.

use glam::DVec3;

use crate::effects::cues::pow0;
use crate::scene::Light;
use crate::spec::ShadingSpec;

/// Colour of a surface point with base colour `base`, unit normal `normal` (as
/// modelled, either side) and unit vector `to_eye`. Every component is in [0, 1].
/// Gooch shading uses the first light (the key); NPR shading the first three
/// (key, fill, rim), which scene resolution guarantees.
pub fn shade(base: [f64; 3], normal: DVec3, to_eye: DVec3, lights: &[Light], s: &ShadingSpec) -> [f64; 3] {
    let b = DVec3::from(base);
    let n = if normal.dot(to_eye) < 0.0 { -normal } else { normal };
    let dir = |i: usize| lights.get(i).map(|l| DVec3::from(l.direction)).unwrap_or(DVec3::Z);
    let radiance = |i: usize| lights.get(i).map(|l| DVec3::from(l.radiance)).unwrap_or(DVec3::ZERO);
    let c = match *s {
        ShadingSpec::Unlit {} => b,
        ShadingSpec::Lambert { ambient, diffuse } => {
            let d: DVec3 = lights
                .iter()
                .map(|l| DVec3::from(l.radiance) * n.dot(DVec3::from(l.direction)).max(0.0))
                .sum();
            b * (ambient + diffuse * d)
        }
        ShadingSpec::Phong {
            ambient,
            diffuse,
            specular,
            shininess,
        } => {
            let mut d = DVec3::ZERO;
            let mut sp = DVec3::ZERO;
            for l in lights {
                let (ld, lr) = (DVec3::from(l.direction), DVec3::from(l.radiance));
                d += lr * n.dot(ld).max(0.0);
                sp += lr * blinn_phong(n, ld, to_eye, shininess);
            }
            b * (ambient + diffuse * d) + specular * sp
        }
        ShadingSpec::Gooch {
            alpha,
            beta,
            blue,
            yellow,
        } => {
            let t = (1.0 + n.dot(dir(0))) * 0.5;
            let cool = DVec3::new(0.0, 0.0, blue) + alpha * b;
            let warm = DVec3::new(yellow, yellow, 0.0) + beta * b;
            cool * (1.0 - t) + warm * t
        }
        ShadingSpec::Npr {
            ambient,
            specular,
            specular_power,
        } => {
            let key = dir(0);
            let nl = n.dot(key);
            let mut c = b * ambient
                + b * radiance(0) * nl.max(0.0)
                + b * radiance(1) * n.dot(dir(1)).max(0.0)
                + b * radiance(2) * n.dot(dir(2));
            if specular && nl > 0.0 {
                let r = 2.0 * nl * n - key;
                c += radiance(0) * 0.5 * pow0(crate::effects::ops::unit(r.dot(to_eye)), specular_power);
            }
            c
        }
    };
    [c.x, c.y, c.z].map(|v| if v.is_finite() { v.clamp(0.0, 1.0) } else { 0.0 })
}

/// One light's Blinn–Phong highlight. The half vector vanishes when the light sits
/// exactly behind the surface opposite the eye; then there is no highlight (and no NaN).
pub fn blinn_phong(n: DVec3, l: DVec3, eye: DVec3, shininess: f64) -> f64 {
    let h = (l + eye).normalize_or_zero();
    // Unit vectors give n·h ≤ 1; rounding can exceed it, and a high exponent would
    // turn that into a highlight brighter than the light.
    pow0(crate::effects::ops::unit(n.dot(h)), shininess)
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

    fn phong() -> ShadingSpec {
        ShadingSpec::default()
    }

    #[test]
    fn back_faces_are_lit_like_front_faces() {
        let l = [light([0.0, 0.0, 1.0]), light([0.3, 0.2, 1.0]), light([0.0, 0.5, -1.0])];
        for s in [
            phong(),
            ShadingSpec::Npr {
                ambient: 0.3,
                specular: true,
                specular_power: 16.0,
            },
        ] {
            let front = shade([0.5; 3], DVec3::Z, DVec3::Z, &l, &s);
            let back = shade([0.5; 3], -DVec3::Z, DVec3::Z, &l, &s);
            assert_eq!(front, back);
        }
    }

    #[test]
    fn light_exactly_opposite_the_eye_gives_no_nan() {
        let c = shade([0.5; 3], DVec3::X, DVec3::Z, &[light([0.0, 0.0, -1.0])], &phong());
        assert!(c.iter().all(|v| v.is_finite()));
        assert_eq!(c, [0.5 * 0.25; 3]);
    }

    #[test]
    fn grazing_light_and_view_stay_in_range() {
        let s = ShadingSpec::Phong {
            ambient: 0.25,
            diffuse: 0.75,
            specular: 0.2,
            shininess: 1.0,
        };
        for d in [[1.0, 0.0, 1e-12], [1.0, 0.0, 0.0], [0.0, 1.0, -1e-300]] {
            let c = shade([1.0; 3], DVec3::Z, DVec3::X, &[light(d)], &s);
            assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "{c:?}");
        }
    }

    #[test]
    fn unlit_and_lambert_and_strong_lights_are_clamped() {
        assert_eq!(
            shade([0.2, 0.4, 0.6], DVec3::Z, DVec3::Z, &[], &ShadingSpec::Unlit {}),
            [0.2, 0.4, 0.6]
        );
        let strong = Light {
            direction: [0.0, 0.0, 1.0],
            radiance: [100.0; 3],
        };
        let lambert = ShadingSpec::Lambert {
            ambient: 0.25,
            diffuse: 0.75,
        };
        assert_eq!(shade([0.5; 3], DVec3::Z, DVec3::Z, &[strong], &lambert), [1.0; 3]);
    }

    #[test]
    fn gooch_goes_from_cool_to_warm() {
        let s = ShadingSpec::Gooch {
            alpha: 0.25,
            beta: 0.5,
            blue: 0.4,
            yellow: 0.4,
        };
        let lit = shade([0.0; 3], DVec3::Z, DVec3::Z, &[light([0.0, 0.0, 1.0])], &s);
        assert_eq!(lit, [0.4, 0.4, 0.0], "facing the light: pure warm");
        let away = shade([0.0; 3], DVec3::X, DVec3::X, &[light([-1.0, 0.0, 0.0])], &s);
        assert_eq!(away, [0.0, 0.0, 0.4], "facing away: pure cool");
    }

    #[test]
    fn npr_rim_light_is_signed_but_the_result_clamped() {
        let s = ShadingSpec::Npr {
            ambient: 0.3,
            specular: false,
            specular_power: 32.0,
        };
        let l = [light([0.0, 0.0, 1.0]), light([1.0, 0.0, 0.0]), light([0.0, 0.0, 1.0])];
        // Rim light in front adds; a rim light behind subtracts, but never below 0.
        let c = shade([1.0; 3], DVec3::Z, DVec3::Z, &l, &s);
        assert_eq!(c, [1.0; 3]);
        let behind = [light([0.0, 0.0, 1.0]), light([1.0, 0.0, 0.0]), light([0.0, 0.0, -1.0])];
        let c = shade([0.5; 3], DVec3::Z, DVec3::Z, &behind, &s);
        assert!((c[0] - 0.5 * (0.3 + 1.0 - 1.0)).abs() < 1e-12, "{c:?}");
    }
}
