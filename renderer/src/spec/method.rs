//! The four methods of the thesis's study as presets.

use super::*;

/// The four methods of the thesis's study (chapter 5) as presets. A preset fills in
/// `opacity`, `shading`, `layers.max` and `labels_on_top` where the spec leaves them out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Labels over the object: the object drawn as `opaque` draws it (opacity 1, the same
    /// shading), the labels composited over it without a depth test, so they are always
    /// fully visible (thesis sec. 5.2, method 0: the surface "is occluded by text", which
    /// only makes sense if the surface is there; its results show the shape was seen).
    LabelsOver,
    /// Classic semi-transparency: every mesh at its base opacity (0.5 by default).
    Classic,
    /// Ghosting: opacity from shape and depth cues,
    /// `probsum(curvature(sP=0.25), fog(dP=5))`, with NPR three-point shading (thesis
    /// fig. 4.8; its dP = 25 is in other units, see docs/effects.md).
    Ghosting,
    /// Opaque and depth-tested: opacity 1, one layer (one more per label, so that a
    /// label in front blends its anti-aliased edges with the surface), labels behind the
    /// surface hidden.
    Opaque,
}

impl Method {
    pub const ALL: [Method; 4] = [Method::LabelsOver, Method::Classic, Method::Ghosting, Method::Opaque];

    pub fn name(self) -> &'static str {
        match self {
            Method::LabelsOver => "labels-over",
            Method::Classic => "classic",
            Method::Ghosting => "ghosting",
            Method::Opaque => "opaque",
        }
    }

    /// The opacity expression of the preset.
    pub fn opacity(self) -> OpacityExpr {
        match self {
            Method::LabelsOver => OpacityExpr::Constant(1.0),
            Method::Classic => OpacityExpr::base(),
            Method::Ghosting => {
                OpacityExpr::from_json(&serde_json::json!("probsum(curvature(sP=0.25), fog(dP=5))"), "method")
                    .expect("the preset parses")
            }
            Method::Opaque => OpacityExpr::Constant(1.0),
        }
    }

    pub fn shading(self) -> ShadingSpec {
        match self {
            Method::Ghosting => ShadingSpec::Npr {
                ambient: default_npr_ambient(),
                specular: false,
                specular_power: default_shininess(),
            },
            _ => ShadingSpec::default(),
        }
    }

    /// The layer budget of the preset for a scene with `labels` labels. An opaque model
    /// hides everything behind its first sample, but a label blends its anti-aliased
    /// edge with what lies behind it: each label adds at most one sample in front, so
    /// 1 + labels layers are exact for `opaque` and `labels-over`.
    pub fn max_layers(self, labels: usize) -> u32 {
        match self {
            Method::Opaque | Method::LabelsOver => 1 + labels as u32,
            _ => default_max_layers(),
        }
    }

    /// Whether the preset draws labels without a depth test.
    pub fn labels_on_top(self) -> bool {
        self == Method::LabelsOver
    }
}
