//! Materials, per-mesh overrides, lights, shading models, edges and colour modes.

use super::*;

/// Appearance shared by all meshes unless a mesh overrides it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Base colour. When absent, mesh `i` takes colour `i` of the default palette.
    #[serde(default, alias = "color", skip_serializing_if = "Option::is_none")]
    pub colour: Option<Rgb>,
    #[serde(default = "default_opacity")]
    pub opacity: f64,
    /// Importance in [0, 1], used by importance-driven cues and colouring.
    #[serde(default = "default_importance")]
    pub importance: f64,
}

pub(crate) fn default_opacity() -> f64 {
    0.5
}

/// The middle of the range, so that every importance-driven effect shows the model when
/// a spec sets no importance: the `importance` cue is then as opaque as `classic`,
/// Bruckner's `importance^(…)` rises from 0.5 on surfaces facing the light to 1 at
/// contours, and attention colouring keeps half the saturation. With 0 (the earlier
/// default) the first two were invisible: `0^x` = 0 for every exponent > 0.
pub fn default_importance() -> f64 {
    0.5
}

impl Default for MaterialSpec {
    fn default() -> Self {
        MaterialSpec {
            colour: None,
            opacity: default_opacity(),
            importance: default_importance(),
        }
    }
}

/// Per-mesh override, keyed by the OBJ object/group name.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct MeshOverride {
    #[serde(default, alias = "color", skip_serializing_if = "Option::is_none")]
    pub colour: Option<Rgb>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub importance: Option<f64>,
    /// A hidden mesh is not drawn at all (it still counts for fitting the view, so
    /// hiding an inner structure does not move the outer one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visible: Option<bool>,
}

/// A directional light in view space.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LightSpec {
    /// Direction from the surface towards the light, in view space (+X right, +Y up,
    /// +Z towards the viewer). Need not be normalised; must not be zero.
    pub direction: [f64; 3],
    #[serde(default = "white_rgb", alias = "color")]
    pub colour: Rgb,
    #[serde(default = "default_intensity")]
    pub intensity: f64,
}

pub(crate) fn white() -> Colour {
    Colour::WHITE
}

pub(crate) fn white_rgb() -> Rgb {
    Rgb::WHITE
}

pub(crate) fn default_intensity() -> f64 {
    1.0
}

/// The default key light: from the upper left and in front, the convention of
/// shape-from-shading studies (people assume light from above).
pub fn default_lights() -> Vec<LightSpec> {
    vec![LightSpec {
        direction: [-0.4, 0.6, 1.0],
        colour: Rgb::WHITE,
        intensity: 1.0,
    }]
}

/// The default three-point rig: the key light, a dimmer fill from the lower right and a
/// rim light from behind (listing 2.2 names them L1, L2, L3).
pub fn three_point_lights() -> Vec<LightSpec> {
    let light = |direction, intensity| LightSpec {
        direction,
        colour: Rgb::WHITE,
        intensity,
    };
    vec![
        light([-0.4, 0.6, 1.0], 1.0),
        light([0.7, -0.2, 0.6], 0.5),
        light([0.0, 0.4, -1.0], 0.6),
    ]
}

/// How surfaces are lit. The object names its model; each model has its parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "lowercase", deny_unknown_fields)]
pub enum ShadingSpec {
    /// Base colour only.
    Unlit {},
    /// Ambient + diffuse.
    Lambert {
        #[serde(default = "default_ambient")]
        ambient: f64,
        #[serde(default = "default_diffuse")]
        diffuse: f64,
    },
    /// Ambient + diffuse + Blinn–Phong specular.
    Phong {
        #[serde(default = "default_ambient")]
        ambient: f64,
        #[serde(default = "default_diffuse")]
        diffuse: f64,
        #[serde(default = "default_specular")]
        specular: f64,
        #[serde(default = "default_shininess")]
        shininess: f64,
    },
    /// Gooch's cool-to-warm shading (eq. 2.5, listing 2.1) with the key light:
    /// `mix((0, 0, blue) + alpha·c, (yellow, yellow, 0) + beta·c, (1 + n·l) / 2)`.
    Gooch {
        #[serde(default = "default_gooch_alpha")]
        alpha: f64,
        #[serde(default = "default_gooch_beta")]
        beta: f64,
        #[serde(default = "default_gooch_blue_yellow")]
        blue: f64,
        #[serde(default = "default_gooch_blue_yellow")]
        yellow: f64,
    },
    /// NPR three-point lighting (listing 2.2): key, fill and rim light, optionally a
    /// specular highlight from the key light.
    Npr {
        #[serde(default = "default_npr_ambient")]
        ambient: f64,
        #[serde(default)]
        specular: bool,
        #[serde(default = "default_shininess")]
        specular_power: f64,
    },
}

pub(crate) fn default_ambient() -> f64 {
    0.25
}
pub(crate) fn default_diffuse() -> f64 {
    0.75
}
pub(crate) fn default_specular() -> f64 {
    0.2
}
pub(crate) fn default_shininess() -> f64 {
    32.0
}
pub(crate) fn default_gooch_alpha() -> f64 {
    0.25
}
pub(crate) fn default_gooch_beta() -> f64 {
    0.5
}
pub(crate) fn default_gooch_blue_yellow() -> f64 {
    0.4
}
pub(crate) fn default_npr_ambient() -> f64 {
    0.3
}

impl Default for ShadingSpec {
    fn default() -> Self {
        ShadingSpec::Phong {
            ambient: default_ambient(),
            diffuse: default_diffuse(),
            specular: default_specular(),
            shininess: default_shininess(),
        }
    }
}

impl ShadingSpec {
    pub fn name(&self) -> &'static str {
        match self {
            ShadingSpec::Unlit {} => "unlit",
            ShadingSpec::Lambert { .. } => "lambert",
            ShadingSpec::Phong { .. } => "phong",
            ShadingSpec::Gooch { .. } => "gooch",
            ShadingSpec::Npr { .. } => "npr",
        }
    }

    pub(crate) fn validate(&self) -> Result<()> {
        match *self {
            ShadingSpec::Unlit {} => Ok(()),
            ShadingSpec::Lambert { ambient, diffuse } => {
                unit("shading.ambient", ambient)?;
                unit("shading.diffuse", diffuse)
            }
            ShadingSpec::Phong {
                ambient,
                diffuse,
                specular,
                shininess,
            } => {
                unit("shading.ambient", ambient)?;
                unit("shading.diffuse", diffuse)?;
                unit("shading.specular", specular)?;
                exponent("shading.shininess", shininess)
            }
            ShadingSpec::Gooch {
                alpha,
                beta,
                blue,
                yellow,
            } => {
                unit("shading.alpha", alpha)?;
                unit("shading.beta", beta)?;
                unit("shading.blue", blue)?;
                unit("shading.yellow", yellow)
            }
            ShadingSpec::Npr {
                ambient,
                specular_power,
                ..
            } => {
                unit("shading.ambient", ambient)?;
                exponent("shading.specular_power", specular_power)
            }
        }
    }
}

/// Dark contours where curvature is high (thesis 2.3.2.1, "edge detection").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EdgesSpec {
    /// Curvature above which a sample becomes an edge, rising to full strength at 1.
    #[serde(default = "default_edge_threshold")]
    pub threshold: f64,
    #[serde(default = "black", alias = "color")]
    pub colour: Rgb,
    /// Edges are drawn opaque (opacity raised to the edge strength), as contours are.
    #[serde(default = "yes")]
    pub opaque: bool,
    /// Depth gain of the curvature measure (eq. 2.8).
    #[serde(default = "default_depth_gain")]
    pub depth_gain: f64,
}

pub(crate) fn default_edge_threshold() -> f64 {
    0.5
}
pub(crate) fn default_depth_gain() -> f64 {
    10.0
}
pub(crate) fn black() -> Rgb {
    Rgb([0.0; 3])
}

/// A colour mode that replaces or modifies the base colour before shading.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "mode", rename_all = "lowercase", deny_unknown_fields)]
pub enum ColourSpec {
    /// Chromadepth-style colour by depth (after eq. 2.4): warm near, cool far.
    Chromadepth {
        #[serde(default = "chroma_near")]
        near: Rgb,
        #[serde(default = "chroma_far")]
        far: Rgb,
        /// Weight of eq. 2.4's distance term (distance to the next sample × far colour).
        #[serde(default)]
        distance_weight: f64,
        /// Weight of eq. 2.4's curvature term (darkens curved regions).
        #[serde(default)]
        curvature_weight: f64,
    },
    /// Importance colouring ("attention"): unimportant meshes fade to grey.
    Attention {},
}

impl ColourSpec {
    /// The mode's name, as the spec writes it.
    pub fn name(&self) -> &'static str {
        match self {
            ColourSpec::Chromadepth { .. } => "chromadepth",
            ColourSpec::Attention {} => "attention",
        }
    }
}

pub(crate) fn chroma_near() -> Rgb {
    Rgb([1.0, 0.85, 0.1])
}
pub(crate) fn chroma_far() -> Rgb {
    Rgb([0.1, 0.3, 1.0])
}
