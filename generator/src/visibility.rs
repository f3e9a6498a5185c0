//! What a label looks like in a rendered stimulus: how much of its lettering can be
//! seen, and with what contrast, in each method. The generator places labels by the
//! geometry, but whether a trial can be answered depends on the image a participant
//! gets. So every label is also measured in the stimulus as the server renders it (the
//! same spec, in each method, through the exact reference renderer that the GPU is
//! tested against) and compared with the same render without the labels.
//!
//! The rules of what each method must show come from the thesis (sec. 5.2): text "will
//! be readable" in methods 0–2 and "will not be readable" in the opaque method when the
//! label is behind the surface; in the opaque method "the depth is possible to decide
//! only by visibility discontinuities", so a depth label must cross the visible surface.

use std::collections::BTreeMap;

use diaphane_renderer::StudyMethod;
use diaphane_renderer::composite::quantize;
use diaphane_renderer::{PixelRect, Reference, Scene};
use serde::{Deserialize, Serialize};

/// A pixel belongs to a label's lettering when the glyph atlas under its centre has at
/// least this coverage: the letters' strokes, not the anti-aliased fringe around them
/// (which half-covered pixels would let the background dominate).
pub const GLYPH_INK: f32 = 0.5;

/// A glyph pixel is seen when the label gives it a Michelson contrast (in linear
/// luminance, against the same pixel without the label) of at least this: three times
/// the ~1 % contrast threshold of daylight vision for large targets, so that "seen" does
/// not hinge on a display's last bit or on the GPU-versus-reference tolerance.
pub const SEEN_CONTRAST: f64 = 0.03;

/// Readable text: at least this share of the lettering is seen ...
pub const READABLE_SEEN: f64 = 0.9;

/// ... with a median Michelson contrast of at least this. Reading speed of normally
/// sighted readers stays near its maximum down to a contrast of about 0.1 for letters
/// of about half a degree, the labels' size at a usual viewing distance (Legge, Rubin &
/// Luebker 1987, "Psychophysics of reading V"); half as much again leaves a margin for
/// participants' own, uncalibrated screens and room light. Through one layer of classic
/// transparency a black label on the shaded model has about 0.3; through two, about
/// 0.15; through three, well under 0.1.
pub const READABLE_CONTRAST: f64 = 0.15;

/// A label crosses the visible surface when between these shares of its lettering are
/// seen in the opaque method: the visibility discontinuity the thesis's method 3 relies
/// on must be there, with enough of the label on either side of it to see where the
/// surface cuts it (the shares that the study-validity review found unanswerable: 23 of
/// 34 demo labels fully hidden, 4 more under 15 %).
pub const CROSSING_MIN_SEEN: f64 = 0.15;
pub const CROSSING_MAX_SEEN: f64 = 0.85;

/// A label hidden by the opaque surface shows at most this share of its lettering (a
/// letter's fringe where the box meets a contour), so its word cannot be read.
pub const HIDDEN_MAX_SEEN: f64 = 0.05;

/// How one label looks in one method's stimulus.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Look {
    /// Share of the label's glyph pixels that the label visibly changes
    /// ([`SEEN_CONTRAST`]).
    pub seen: f64,
    /// Median Michelson contrast, with the label against without, over the glyph pixels
    /// that are seen (0 when none is).
    pub contrast: f64,
}

/// How a label's look falls short of its [`Demand`].
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
pub enum Unmet {
    #[error("only {} of its lettering can be seen (readable needs {})", percent(*seen), percent(READABLE_SEEN))]
    PartlyHidden { seen: f64 },
    #[error("its lettering has a contrast of {contrast:.2} (readable needs {READABLE_CONTRAST})")]
    Faint { contrast: f64 },
    #[error(
        "{} of its lettering can be seen; crossing the surface needs {}–{}",
        percent(*seen),
        percent(CROSSING_MIN_SEEN),
        percent(CROSSING_MAX_SEEN)
    )]
    NotCrossing { seen: f64 },
    #[error("the part in front of the surface has a contrast of {contrast:.2} (needs {READABLE_CONTRAST})")]
    FaintInFront { contrast: f64 },
    #[error("{} of its lettering shows through the opaque surface (hidden allows {})", percent(*seen), percent(HIDDEN_MAX_SEEN))]
    ShowsThrough { seen: f64 },
}

fn percent(x: f64) -> String {
    format!("{:.0} %", x * 100.0)
}

/// What a label must look like in a method, by what the trial asks of it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Demand {
    /// The word can be read.
    Readable,
    /// The label is partly seen: the surface visibly cuts it.
    Crossing,
    /// The word is hidden by the surface.
    Hidden,
}

impl Demand {
    pub fn name(self) -> &'static str {
        match self {
            Demand::Readable => "readable",
            Demand::Crossing => "crossing the surface",
            Demand::Hidden => "hidden",
        }
    }

    /// Whether `look` meets the demand; otherwise why not.
    pub fn check(self, look: &Look) -> Result<(), Unmet> {
        match self {
            Demand::Readable if !(look.seen >= READABLE_SEEN) => Err(Unmet::PartlyHidden { seen: look.seen }),
            Demand::Readable if !(look.contrast >= READABLE_CONTRAST) => Err(Unmet::Faint {
                contrast: look.contrast,
            }),
            Demand::Crossing if !(CROSSING_MIN_SEEN..=CROSSING_MAX_SEEN).contains(&look.seen) => {
                Err(Unmet::NotCrossing { seen: look.seen })
            }
            Demand::Crossing if !(look.contrast >= READABLE_CONTRAST) => Err(Unmet::FaintInFront {
                contrast: look.contrast,
            }),
            Demand::Hidden if !(look.seen <= HIDDEN_MAX_SEEN) => Err(Unmet::ShowsThrough { seen: look.seen }),
            _ => Ok(()),
        }
    }

    /// The demand on the text label of a shape scene in `method`, derived from its
    /// definition (`labels` labels in the scene). The thesis (sec. 5.2) demands text
    /// hidden in its opaque method and readable in the others; a method of one's own
    /// gets the opaque demand exactly when it shows what opaque shows (every sample
    /// opaque and depth-tested, with a layer for the surface behind each label:
    /// [`StudyMethod::is_opaque`]), and readable otherwise, labels on top included.
    pub fn text_label(method: &StudyMethod, labels: usize) -> Demand {
        Derived::of(method, labels).text
    }

    /// The demand on each label of a depth scene in `method`: crossing the surface
    /// where the method is opaque (depth can then be told only by where a label
    /// disappears), readable otherwise.
    pub fn depth_label(method: &StudyMethod, labels: usize) -> Demand {
        Derived::of(method, labels).depth
    }
}

/// What a method demands of its labels, and why: what `diaphane study audit` shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Derived {
    pub text: Demand,
    pub depth: Demand,
    pub why: &'static str,
}

impl Derived {
    pub fn of(method: &StudyMethod, labels: usize) -> Derived {
        if method.labels_on_top() {
            Derived {
                text: Demand::Readable,
                depth: Demand::Readable,
                why: "labels on top: never hidden by the surface, so readable",
            }
        } else if method.is_opaque(labels) {
            Derived {
                text: Demand::Hidden,
                depth: Demand::Crossing,
                why: "every sample opaque and depth-tested: the thesis's opaque demands (text hidden, depth labels crossing)",
            }
        } else {
            Derived {
                text: Demand::Readable,
                depth: Demand::Readable,
                why: "see-through: a label behind the surface must still be read",
            }
        }
    }
}

/// Relative luminance (Rec. 709 primaries, linear) of a composite pixel as displayed:
/// quantised to 8 bits as the stimulus PNG is, over a white page, sRGB-decoded.
fn displayed_luminance(c: [f32; 4]) -> f64 {
    let linear = |k: usize| {
        let a = c[3] as f64;
        let v = quantize(c[k] as f64 * a + (1.0 - a)) as f64 / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * linear(0) + 0.7152 * linear(1) + 0.0722 * linear(2)
}

/// Michelson contrast of two luminances; 0 for two blacks (nothing to tell apart).
fn michelson(a: f64, b: f64) -> f64 {
    if a + b > 0.0 { (a - b).abs() / (a + b) } else { 0.0 }
}

/// The pixel rectangle a label's screen box touches.
fn label_rect(scene: &Scene, bbox: [f64; 4]) -> PixelRect {
    let (w, h) = (scene.width() as f64, scene.height() as f64);
    let lo = |v: f64, max: f64| v.floor().clamp(0.0, max) as u32;
    let hi = |v: f64, max: f64| v.ceil().clamp(0.0, max) as u32;
    PixelRect {
        x0: lo(bbox[0], w),
        y0: lo(bbox[1], h),
        x1: hi(bbox[2], w),
        y1: hi(bbox[3], h),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    }
}

/// How each of the scene's labels looks in its stimulus, in label order, measured with
/// `reference` (a reference of this very scene). A label without a screen box or without
/// a glyph pixel looks unseen.
pub fn measure(reference: &Reference<'_>, scene: &Scene) -> diaphane_renderer::Result<Vec<Look>> {
    let mut looks = Vec::with_capacity(scene.labels.len());
    for label in &scene.labels {
        let Some(bbox) = label.bbox else {
            looks.push(Look {
                seen: 0.0,
                contrast: 0.0,
            });
            continue;
        };
        let rect = label_rect(scene, bbox);
        let with = reference.composite_window(rect, true)?;
        let without = reference.composite_window(rect, false)?;
        let mut glyphs = 0u32;
        let mut seen = Vec::new();
        let w = rect.width();
        for (i, (a, b)) in with.iter().zip(&without).enumerate() {
            let (x, y) = ((rect.x0 as usize + i % w) as f64, (rect.y0 as usize + i / w) as f64);
            if reference.label_coverage(x + 0.5, y + 0.5, label.mesh) < GLYPH_INK {
                continue;
            }
            glyphs += 1;
            let c = michelson(displayed_luminance(*a), displayed_luminance(*b));
            if c >= SEEN_CONTRAST {
                seen.push(c);
            }
        }
        looks.push(if glyphs == 0 {
            Look {
                seen: 0.0,
                contrast: 0.0,
            }
        } else {
            Look {
                seen: seen.len() as f64 / glyphs as f64,
                contrast: median(seen),
            }
        });
    }
    Ok(looks)
}

/// How one label looks in each method (by name), as a package stores it.
pub type Looks = BTreeMap<String, Look>;

#[cfg(test)]
mod tests {
    use super::*;

    fn look(seen: f64, contrast: f64) -> Look {
        Look { seen, contrast }
    }

    #[test]
    fn demands_hold_at_their_edges() {
        assert!(Demand::Readable.check(&look(READABLE_SEEN, READABLE_CONTRAST)).is_ok());
        assert!(Demand::Readable.check(&look(READABLE_SEEN - 1e-9, 1.0)).is_err());
        assert!(Demand::Readable.check(&look(1.0, READABLE_CONTRAST - 1e-9)).is_err());
        assert!(Demand::Crossing.check(&look(CROSSING_MIN_SEEN, 0.5)).is_ok());
        assert!(Demand::Crossing.check(&look(CROSSING_MAX_SEEN, 0.5)).is_ok());
        assert!(Demand::Crossing.check(&look(CROSSING_MIN_SEEN - 1e-9, 0.5)).is_err());
        assert!(Demand::Crossing.check(&look(CROSSING_MAX_SEEN + 1e-9, 0.5)).is_err());
        assert!(Demand::Crossing.check(&look(0.5, READABLE_CONTRAST - 1e-9)).is_err());
        assert!(
            Demand::Crossing.check(&look(1.0, 1.0)).is_err(),
            "fully seen is not crossing"
        );
        assert!(
            Demand::Crossing.check(&look(0.0, 0.0)).is_err(),
            "fully hidden is not crossing"
        );
        assert!(Demand::Hidden.check(&look(0.0, 0.0)).is_ok());
        assert!(Demand::Hidden.check(&look(HIDDEN_MAX_SEEN, 1.0)).is_ok());
        assert!(Demand::Hidden.check(&look(HIDDEN_MAX_SEEN + 1e-9, 1.0)).is_err());
        // A NaN never passes.
        assert!(Demand::Readable.check(&look(f64::NAN, 1.0)).is_err());
        assert!(Demand::Readable.check(&look(1.0, f64::NAN)).is_err());
        assert!(Demand::Crossing.check(&look(f64::NAN, 1.0)).is_err());
        assert!(Demand::Crossing.check(&look(0.5, f64::NAN)).is_err());
        assert!(Demand::Hidden.check(&look(f64::NAN, 0.0)).is_err());
    }

    #[test]
    fn the_thesis_demands_by_method() {
        use diaphane_renderer::spec::Method;
        for m in Method::ALL {
            for labels in [1, 2] {
                let m = StudyMethod::Preset(m);
                let (text, depth) = (Demand::text_label(&m, labels), Demand::depth_label(&m, labels));
                if m.preset() == Some(Method::Opaque) {
                    assert_eq!((text, depth), (Demand::Hidden, Demand::Crossing));
                } else {
                    assert_eq!((text, depth), (Demand::Readable, Demand::Readable), "{m:?}");
                }
            }
        }
    }

    #[test]
    fn own_methods_demands_follow_their_definition() {
        let own = |v: serde_json::Value| StudyMethod::from_value(&v).unwrap();
        let opaque_like = own(serde_json::json!({"name": "flat", "opacity": 1, "shading": {"model": "unlit"}}));
        assert_eq!(Derived::of(&opaque_like, 2).text, Demand::Hidden);
        assert_eq!(Derived::of(&opaque_like, 2).depth, Demand::Crossing);
        // Opaque, but without a layer for the surface behind each label: what it shows
        // is not opaque's, so nothing is assumed hidden.
        let starved = own(serde_json::json!({"name": "one", "opacity": 1, "layers": {"max": 2}}));
        assert_eq!(Derived::of(&starved, 2).depth, Demand::Readable);
        let on_top = own(serde_json::json!({"name": "top", "opacity": 1, "labels_on_top": true}));
        assert_eq!(Derived::of(&on_top, 1).text, Demand::Readable);
        let bruckner = own(serde_json::json!({"name": "cp", "opacity": "bruckner(dP=2, sP=2.5)"}));
        assert_eq!(Derived::of(&bruckner, 1).text, Demand::Readable);
    }

    #[test]
    fn median_luminance_and_contrast_at_their_edges() {
        assert_eq!(median(vec![]), 0.0);
        assert_eq!(median(vec![3.0]), 3.0);
        assert_eq!(median(vec![4.0, 1.0]), 2.5);
        assert!((displayed_luminance([1.0, 1.0, 1.0, 1.0]) - 1.0).abs() < 1e-12);
        assert_eq!(displayed_luminance([0.0, 0.0, 0.0, 1.0]), 0.0);
        // Fully transparent is the white page.
        assert!((displayed_luminance([0.0, 0.0, 0.0, 0.0]) - 1.0).abs() < 1e-12);
        // sRGB mid grey (188/255 is about 50 % luminance).
        let grey = 188.0 / 255.0;
        assert!((displayed_luminance([grey, grey, grey, 1.0]) - 0.5).abs() < 0.01);
        assert_eq!(michelson(0.0, 0.0), 0.0);
        assert_eq!(michelson(1.0, 0.0), 1.0);
        assert!((michelson(0.75, 0.25) - 0.5).abs() < 1e-12);
    }
}
