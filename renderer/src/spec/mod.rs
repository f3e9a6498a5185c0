//! The scene spec: what a person writes in JSON to describe one stimulus.
//!
//! Parsing is strict: unknown fields are errors, and every value is range-checked with
//! the dotted path of the field in the message (`camera.zoom: must be > 0, got -1`).
//! Defaults are explicit functions so that `docs/scene-spec.md` can quote them and the
//! resolved spec written to the manifest shows every value that was used.

use std::collections::BTreeMap;
use std::fmt;

use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::{Deserialize, Serialize, Serializer};

use crate::effects::expr::OpacityExpr;
use crate::error::{RenderError, Result};

/// Largest image side. wgpu's default `max_texture_dimension_2d` is 8192.
pub const MAX_SIDE: u32 = 8192;
/// Largest pixel count (4096²). Each pixel holds about 60 bytes of GPU state while
/// peeling, so this bounds the renderer's memory to roughly a gigabyte.
pub const MAX_PIXELS: u64 = 4096 * 4096;
/// Largest layer budget. Depth complexity of the shipped models stays below 40.
pub const MAX_LAYERS: u32 = 256;
/// Largest clip distance (fitted units: the model's bounding sphere has radius 1).
/// Far beyond it, f32 depth arithmetic on the GPU would lose the model's detail.
pub const MAX_CLIP_DISTANCE: f64 = 1e4;
/// Most lights a scene may have (a uniform array on the GPU).
pub const MAX_LIGHTS: usize = 8;

/// A colour with alpha (the background), display-referred, components in [0, 1].
///
/// Written as `[r, g, b]`, `[r, g, b, a]` or `"#rrggbb"` / `"#rrggbbaa"`; always
/// serialised as `[r, g, b, a]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Colour(pub [f64; 4]);

/// A colour without alpha (surfaces and lights, whose opacity is a separate field):
/// `[r, g, b]` or `"#rrggbb"`. An alpha here would be ambiguous with `opacity`, so it is
/// an error rather than something silently ignored.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rgb(pub [f64; 3]);

impl Colour {
    pub const WHITE: Colour = Colour([1.0, 1.0, 1.0, 1.0]);

    pub fn rgb(&self) -> [f64; 3] {
        [self.0[0], self.0[1], self.0[2]]
    }

    pub fn alpha(&self) -> f64 {
        self.0[3]
    }
}

impl Rgb {
    pub const WHITE: Rgb = Rgb([1.0, 1.0, 1.0]);
}

fn colour_from_hex(s: &str) -> Option<[f64; 4]> {
    let hex = s.strip_prefix('#')?;
    if !(hex.len() == 6 || hex.len() == 8) || !hex.bytes().all(|b| b.is_ascii_hexdigit()) {
        return None;
    }
    let byte = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).ok().map(|v| v as f64 / 255.0);
    let a = if hex.len() == 8 { byte(6)? } else { 1.0 };
    Some([byte(0)?, byte(2)?, byte(4)?, a])
}

/// Parses either colour form; `with_alpha` says whether a fourth component is allowed.
struct ColourVisitor {
    with_alpha: bool,
}

impl ColourVisitor {
    fn expected(&self) -> &'static str {
        if self.with_alpha {
            "[r, g, b], [r, g, b, a] with components in [0, 1], or \"#rrggbb\" / \"#rrggbbaa\""
        } else {
            "[r, g, b] with components in [0, 1], or \"#rrggbb\" (opacity is a separate field)"
        }
    }
}

impl<'de> Visitor<'de> for ColourVisitor {
    type Value = [f64; 4];
    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        f.write_str(self.expected())
    }
    fn visit_str<E: de::Error>(self, v: &str) -> std::result::Result<[f64; 4], E> {
        match colour_from_hex(v) {
            Some(c) if self.with_alpha || v.len() == 7 => Ok(c),
            _ => Err(E::custom(format!("colour {v:?} is not {}", self.expected()))),
        }
    }
    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<[f64; 4], A::Error> {
        let max = if self.with_alpha { 4 } else { 3 };
        let mut c = [1.0f64; 4];
        let mut n = 0;
        while let Some(v) = seq.next_element::<f64>()? {
            if n == max {
                return Err(de::Error::custom(format!(
                    "too many components; expected {}",
                    self.expected()
                )));
            }
            if !(0.0..=1.0).contains(&v) {
                return Err(de::Error::custom(format!("colour component {v} is outside [0, 1]")));
            }
            c[n] = v;
            n += 1;
        }
        if n < 3 {
            return Err(de::Error::custom(format!(
                "a colour has at least 3 components, got {n}"
            )));
        }
        Ok(c)
    }
}

impl Serialize for Colour {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Colour {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(ColourVisitor { with_alpha: true }).map(Colour)
    }
}

impl Serialize for Rgb {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        self.0.serialize(s)
    }
}

impl<'de> Deserialize<'de> for Rgb {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        d.deserialize_any(ColourVisitor { with_alpha: false })
            .map(|c| Rgb([c[0], c[1], c[2]]))
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    #[default]
    Orthographic,
    Perspective,
}

/// An orbit camera around the fitted model (the model is scaled into the unit sphere).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    #[serde(default)]
    pub projection: Projection,
    /// Rotation of the camera around the model's up axis (+Y); positive moves the
    /// camera towards +X, so the model's right side turns into view.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Elevation of the camera; positive looks down on the model.
    #[serde(default)]
    pub pitch_deg: f64,
    /// Rotation of the image around the viewing axis, counter-clockwise on screen.
    #[serde(default)]
    pub roll_deg: f64,
    /// Magnification; 1 fits the model's bounding sphere into the shorter image side.
    #[serde(default = "default_zoom")]
    pub zoom: f64,
    /// Vertical field of view of the perspective camera, before zoom (shorter image side).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov_y_deg: Option<f64>,
    /// Near clipping distance from the camera, in fitted units (the model's bounding
    /// sphere has radius 1). Defaults to just in front of the sphere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near: Option<f64>,
    /// Far clipping distance from the camera, in fitted units. Defaults to just behind
    /// the sphere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub far: Option<f64>,
}

fn default_zoom() -> f64 {
    1.0
}

pub const DEFAULT_FOV_Y_DEG: f64 = 30.0;

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            projection: Projection::Orthographic,
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
            zoom: default_zoom(),
            fov_y_deg: None,
            near: None,
            far: None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LayersSpec {
    /// Layer budget: at most this many layers are peeled and composited. Absent: 16,
    /// or the method's (1 for `opaque`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<u32>,
    /// When the budget cuts layers off, keep peeling depth only (no shading) to report
    /// how many layers the scene needs. Costs one depth-only pass per extra layer; a
    /// stimulus server that renders a fixed budget many times can turn it off.
    #[serde(default = "yes")]
    pub measure_depth_complexity: bool,
    /// How the GPU forms the layers; every strategy gives the same layers (see
    /// docs/peeling.md), so this is about time and memory, never about the image.
    #[serde(default, skip_serializing_if = "LayerStrategy::is_auto")]
    pub strategy: LayerStrategy,
}

/// How the GPU renderer forms a scene's layers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LayerStrategy {
    /// Fragment lists where the adapter has them and the scene fits their memory bound,
    /// depth peeling otherwise (the render says which it used, and why).
    #[default]
    Auto,
    /// Two geometry passes per layer, no memory beyond two depth buffers.
    DepthPeeling,
    /// One geometry pass into per-pixel lists in a bounded node pool; a scene that
    /// overflows the pool is an error, never a silently dropped fragment.
    FragmentList,
}

impl LayerStrategy {
    pub fn is_auto(&self) -> bool {
        *self == LayerStrategy::Auto
    }
}

fn default_max_layers() -> u32 {
    16
}

fn yes() -> bool {
    true
}

impl Default for LayersSpec {
    fn default() -> Self {
        LayersSpec {
            max: None,
            measure_depth_complexity: true,
            strategy: LayerStrategy::Auto,
        }
    }
}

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

fn default_opacity() -> f64 {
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

fn white() -> Colour {
    Colour::WHITE
}

fn white_rgb() -> Rgb {
    Rgb::WHITE
}

fn default_intensity() -> f64 {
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

fn default_ambient() -> f64 {
    0.25
}
fn default_diffuse() -> f64 {
    0.75
}
fn default_specular() -> f64 {
    0.2
}
fn default_shininess() -> f64 {
    32.0
}
fn default_gooch_alpha() -> f64 {
    0.25
}
fn default_gooch_beta() -> f64 {
    0.5
}
fn default_gooch_blue_yellow() -> f64 {
    0.4
}
fn default_npr_ambient() -> f64 {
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

    fn validate(&self) -> Result<()> {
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

fn default_edge_threshold() -> f64 {
    0.5
}
fn default_depth_gain() -> f64 {
    10.0
}
fn black() -> Rgb {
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

fn chroma_near() -> Rgb {
    Rgb([1.0, 0.85, 0.1])
}
fn chroma_far() -> Rgb {
    Rgb([0.1, 0.3, 1.0])
}

/// A text label placed in the scene (model coordinates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelSpec {
    pub text: String,
    /// Centre of the label, in the model's coordinates (as in the OBJ file).
    pub position: [f64; 3],
    /// Height of the text's line box, in model units.
    pub height: f64,
    /// The label's facing direction in model coordinates; absent: it faces the camera.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<[f64; 3]>,
    /// The label's up direction in model coordinates; absent: the camera's up.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub up: Option<[f64; 3]>,
    #[serde(default = "black", alias = "color")]
    pub colour: Rgb,
    #[serde(default = "one")]
    pub opacity: f64,
}

fn one() -> f64 {
    1.0
}

/// Longest label text (characters) and most labels in a scene.
pub const MAX_LABEL_CHARS: usize = 64;
pub const MAX_LABELS: usize = 32;

fn default_size() -> [u32; 2] {
    [512, 512]
}

/// The whole scene spec. See `docs/scene-spec.md`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// OBJ file, relative to the model root (the current directory for the CLI).
    pub model: String,
    /// Image width and height in pixels.
    #[serde(default = "default_size")]
    pub size: [u32; 2],
    #[serde(default)]
    pub camera: CameraSpec,
    #[serde(default)]
    pub layers: LayersSpec,
    #[serde(default = "white")]
    pub background: Colour,
    /// Appearance of every mesh, before per-mesh overrides.
    #[serde(default)]
    pub material: MaterialSpec,
    /// Overrides by OBJ object/group name.
    #[serde(default)]
    pub meshes: BTreeMap<String, MeshOverride>,
    /// Lights; absent: the key light, or the three-point rig (key, fill, rim) when NPR
    /// shading or the three-point cue needs three.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lights: Option<Vec<LightSpec>>,
    /// A study method preset (`labels-over`, `classic`, `ghosting`, `opaque`); it fills
    /// in `opacity`, `shading`, `layers.max` and `labels_on_top` where they are left out.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<Method>,
    /// How opaque each sample is: an expression of cues (see docs/effects.md). Absent:
    /// the method's, or `base` (each mesh's opacity).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<OpacityExpr>,
    /// The last sample along each ray is opaque (thesis 2.1.1).
    #[serde(default)]
    pub selective_transparency: bool,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shading: Option<ShadingSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<EdgesSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none", alias = "color")]
    pub colour: Option<ColourSpec>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<LabelSpec>,
    /// Labels are drawn over everything, without a depth test: their samples come first
    /// along every ray, so no surface ever hides them. Absent: the method's (`true` for
    /// `labels-over`), otherwise `false`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels_on_top: Option<bool>,
}

impl SceneSpec {
    /// Parses and validates a scene spec from JSON text.
    pub fn from_json(text: &str) -> Result<SceneSpec> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let spec: SceneSpec = serde_path_to_error::deserialize(de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let path = if path == "." { "(top level)".to_string() } else { path };
            RenderError::spec(path, inner.to_string())
        })?;
        spec.validate()?;
        Ok(spec)
    }

    /// Checks every value that the type system does not. Mesh names are checked later,
    /// against the model, by [`crate::scene::Scene::resolve`].
    pub fn validate(&self) -> Result<()> {
        if self.model.trim().is_empty() {
            return Err(RenderError::spec("model", "must name an OBJ file"));
        }
        let [w, h] = self.size;
        if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
            return Err(RenderError::spec(
                "size",
                format!("each side must be in 1..={MAX_SIDE}, got [{w}, {h}]"),
            ));
        }
        if (w as u64) * (h as u64) > MAX_PIXELS {
            return Err(RenderError::spec(
                "size",
                format!("at most {MAX_PIXELS} pixels (4096²), got {}", w as u64 * h as u64),
            ));
        }
        let c = &self.camera;
        for (name, v) in [
            ("yaw_deg", c.yaw_deg),
            ("pitch_deg", c.pitch_deg),
            ("roll_deg", c.roll_deg),
        ] {
            finite(&format!("camera.{name}"), v)?;
        }
        finite("camera.zoom", c.zoom)?;
        if !(c.zoom >= 1e-3 && c.zoom <= 1000.0) {
            return Err(RenderError::spec(
                "camera.zoom",
                format!("must be in [0.001, 1000], got {}", c.zoom),
            ));
        }
        if let Some(fov) = c.fov_y_deg {
            if c.projection != Projection::Perspective {
                return Err(RenderError::spec(
                    "camera.fov_y_deg",
                    "only applies to \"projection\": \"perspective\"",
                ));
            }
            if !(fov > 0.5 && fov < 170.0) {
                return Err(RenderError::spec(
                    "camera.fov_y_deg",
                    format!("must be in (0.5, 170), got {fov}"),
                ));
            }
        }
        for (name, v) in [("near", c.near), ("far", c.far)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0 && v <= MAX_CLIP_DISTANCE)
            {
                return Err(RenderError::spec(
                    format!("camera.{name}"),
                    format!("must be a distance in (0, {MAX_CLIP_DISTANCE}], got {v}"),
                ));
            }
        }
        // Whichever plane is given must leave room for the other, defaulted or not;
        // nothing is moved silently.
        let (near, far) = c.clip_planes();
        if !(far - near >= 1e-6 * far) {
            let (field, msg) = match (c.near, c.far) {
                (Some(_), None) => (
                    "camera.near",
                    format!("({near}) must be nearer than the default far plane ({far}); set camera.far"),
                ),
                (None, Some(_)) => (
                    "camera.far",
                    format!("({far}) must be farther than the default near plane ({near}); set camera.near"),
                ),
                _ => (
                    "camera.far",
                    format!("must be greater than camera.near ({near}) by a millionth, got {far}"),
                ),
            };
            return Err(RenderError::spec(field, msg));
        }
        if let Some(max) = self.layers.max
            && (max == 0 || max > MAX_LAYERS)
        {
            return Err(RenderError::spec(
                "layers.max",
                format!("must be in 1..={MAX_LAYERS}, got {max}"),
            ));
        }
        unit("material.opacity", self.material.opacity)?;
        unit("material.importance", self.material.importance)?;
        for (name, o) in &self.meshes {
            if let Some(v) = o.opacity {
                unit(&format!("meshes.{name}.opacity"), v)?;
            }
            if let Some(v) = o.importance {
                unit(&format!("meshes.{name}.importance"), v)?;
            }
        }
        let lights = self.lights.as_deref().unwrap_or_default();
        if lights.len() > MAX_LIGHTS {
            return Err(RenderError::spec(
                "lights",
                format!("at most {MAX_LIGHTS} lights, got {}", lights.len()),
            ));
        }
        for (i, l) in lights.iter().enumerate() {
            let path = format!("lights[{i}].direction");
            for v in l.direction {
                finite(&path, v)?;
            }
            let len2: f64 = l.direction.iter().map(|v| v * v).sum();
            if !(len2 > 1e-18) || !len2.is_finite() {
                return Err(RenderError::spec(path, "must be a non-zero finite vector"));
            }
            finite(&format!("lights[{i}].intensity"), l.intensity)?;
            if !(0.0..=100.0).contains(&l.intensity) {
                return Err(RenderError::spec(
                    format!("lights[{i}].intensity"),
                    format!("must be in [0, 100], got {}", l.intensity),
                ));
            }
        }
        if let Some(shading) = &self.shading {
            shading.validate()?;
        }
        if let Some(e) = &self.edges {
            unit("edges.threshold", e.threshold)?;
            finite("edges.depth_gain", e.depth_gain)?;
            if !(0.0..=1000.0).contains(&e.depth_gain) {
                return Err(RenderError::spec(
                    "edges.depth_gain",
                    format!("must be in [0, 1000], got {}", e.depth_gain),
                ));
            }
        }
        if let Some(ColourSpec::Chromadepth {
            distance_weight,
            curvature_weight,
            ..
        }) = &self.colour
        {
            unit("colour.distance_weight", *distance_weight)?;
            unit("colour.curvature_weight", *curvature_weight)?;
        }
        if self.labels.len() > MAX_LABELS {
            return Err(RenderError::spec(
                "labels",
                format!("at most {MAX_LABELS} labels, got {}", self.labels.len()),
            ));
        }
        for (i, l) in self.labels.iter().enumerate() {
            let path = |f: &str| format!("labels[{i}].{f}");
            let chars = l.text.chars().count();
            if chars == 0 || chars > MAX_LABEL_CHARS || l.text.chars().any(char::is_control) {
                return Err(RenderError::spec(
                    path("text"),
                    format!("must be 1 to {MAX_LABEL_CHARS} printable characters, got {chars}"),
                ));
            }
            for v in l.position {
                finite(&path("position"), v)?;
            }
            finite(&path("height"), l.height)?;
            if !(l.height > 0.0) {
                return Err(RenderError::spec(
                    path("height"),
                    format!("must be positive, got {}", l.height),
                ));
            }
            for (field, v) in [("normal", l.normal), ("up", l.up)] {
                if let Some(v) = v {
                    let len2: f64 = v.iter().map(|c| c * c).sum();
                    if !(len2.is_finite() && len2 > 1e-18) {
                        return Err(RenderError::spec(path(field), "must be a non-zero finite vector"));
                    }
                }
            }
            unit(&path("opacity"), l.opacity)?;
        }
        Ok(())
    }
}

/// An exponent of a highlight: at least 1, so that `pow(x, e)` is continuous at
/// `x = 0` (and `pow(0, 0)`, undefined in WGSL, never arises).
fn exponent(path: &str, v: f64) -> Result<()> {
    finite(path, v)?;
    if (1.0..=4096.0).contains(&v) {
        Ok(())
    } else {
        Err(RenderError::spec(path, format!("must be in [1, 4096], got {v}")))
    }
}

fn finite(path: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(RenderError::spec(path, format!("must be a finite number, got {v}")))
    }
}

fn unit(path: &str, v: f64) -> Result<()> {
    finite(path, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(RenderError::spec(path, format!("must be in [0, 1], got {v}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn err(json: &str) -> String {
        SceneSpec::from_json(json).unwrap_err().to_string()
    }

    #[test]
    fn minimal_spec_from_the_issue_parses_with_defaults() {
        let s = SceneSpec::from_json(
            r#"{"model": "models/bunny.obj", "size": [512, 512],
                "camera": {"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15},
                "layers": {"max": 16}}"#,
        )
        .unwrap();
        assert_eq!(s.model, "models/bunny.obj");
        assert_eq!(s.camera.yaw_deg, 30.0);
        assert_eq!(s.camera.projection, Projection::Orthographic);
        assert_eq!(s.layers.max, Some(16));
        assert_eq!(s.material.opacity, 0.5);
        assert_eq!(s.background, Colour::WHITE);
        assert_eq!(s.shading, None, "the scene resolves the default: Phong");
        assert_eq!(s.lights, None, "the scene resolves the default: one key light");
    }

    #[test]
    fn unknown_fields_name_the_field_and_its_parent() {
        let e = err(r#"{"model": "m.obj", "camera": {"yaw": 3}}"#);
        assert!(e.contains("camera") && e.contains("`yaw`"), "{e}");
        let e = err(r#"{"model": "m.obj", "tint": [1,1,1]}"#);
        assert!(e.contains("`tint`"), "{e}");
        let e = err(r#"{"model": "m.obj", "meshes": {"skull": {"opacty": 1}}}"#);
        assert!(e.contains("meshes.skull") && e.contains("`opacty`"), "{e}");
    }

    #[test]
    fn bad_values_name_the_field() {
        for (json, field) in [
            (r#"{"model": "m.obj", "size": [0, 10]}"#, "size"),
            (r#"{"model": "m.obj", "size": [8193, 10]}"#, "size"),
            (r#"{"model": "m.obj", "size": [8192, 8192]}"#, "size"),
            (r#"{"model": "m.obj", "camera": {"zoom": -1}}"#, "camera.zoom"),
            (r#"{"model": "m.obj", "camera": {"zoom": 0}}"#, "camera.zoom"),
            (r#"{"model": "m.obj", "camera": {"zoom": 1e-39}}"#, "camera.zoom"),
            (r#"{"model": "m.obj", "camera": {"far": 1e39}}"#, "camera.far"),
            (r#"{"model": "m.obj", "camera": {"near": 5}}"#, "camera.near"),
            (r#"{"model": "m.obj", "camera": {"far": 1}}"#, "camera.far"),
            (
                r#"{"model": "m.obj", "camera": {"near": 2, "far": 2.0000000001}}"#,
                "camera.far",
            ),
            (r#"{"model": "m.obj", "camera": {"fov_y_deg": 40}}"#, "camera.fov_y_deg"),
            (
                r#"{"model": "m.obj", "camera": {"projection": "perspective", "fov_y_deg": 180}}"#,
                "camera.fov_y_deg",
            ),
            (r#"{"model": "m.obj", "camera": {"near": 2, "far": 1}}"#, "camera.far"),
            (r#"{"model": "m.obj", "camera": {"near": 0}}"#, "camera.near"),
            (
                r#"{"model": "m.obj", "camera": {"projection": "fisheye"}}"#,
                "camera.projection",
            ),
            (r#"{"model": "m.obj", "layers": {"max": 0}}"#, "layers.max"),
            (r#"{"model": "m.obj", "layers": {"max": -3}}"#, "layers.max"),
            (
                r#"{"model": "m.obj", "material": {"opacity": 1.5}}"#,
                "material.opacity",
            ),
            (
                r#"{"model": "m.obj", "meshes": {"a": {"opacity": -0.1}}}"#,
                "meshes.a.opacity",
            ),
            (r#"{"model": "m.obj", "background": [1, 2, 0]}"#, "background"),
            (r#"{"model": "m.obj", "background": [1, 1]}"#, "background"),
            (r##"{"model": "m.obj", "background": "#12"}"##, "background"),
            (
                r#"{"model": "m.obj", "material": {"colour": [1, 0, 0, 0.5]}}"#,
                "material.colour",
            ),
            (
                r##"{"model": "m.obj", "meshes": {"a": {"colour": "#ff000080"}}}"##,
                "meshes.a.colour",
            ),
            (
                r#"{"model": "m.obj", "lights": [{"direction": [0, 0, 1], "colour": [1, 1, 1, 1]}]}"#,
                "lights[0].colour",
            ),
            (
                r#"{"model": "m.obj", "lights": [{"direction": [0, 0, 0]}]}"#,
                "lights[0].direction",
            ),
            (
                r#"{"model": "m.obj", "shading": {"model": "phong", "shininess": 0}}"#,
                "shading.shininess",
            ),
            (r#"{"model": "m.obj", "shading": {"model": "toon"}}"#, "shading.model"),
            (r#"{"model": ""}"#, "model"),
        ] {
            let e = err(json);
            assert!(e.contains(field), "{json}: {e}");
        }
    }

    #[test]
    fn missing_model_and_syntax_errors_are_reported() {
        assert!(err(r#"{"size": [1, 1]}"#).contains("`model`"));
        let e = err("{\"model\": \"m.obj\",\n  \"size\": [1, }");
        assert!(e.contains("line 2"), "{e}");
    }

    #[test]
    fn colours_accept_three_forms_and_serialise_as_rgba() {
        let s = SceneSpec::from_json(
            r##"{"model": "m.obj", "background": "#ff000080", "material": {"color": [0, 1, 0]}}"##,
        )
        .unwrap();
        assert_eq!(s.background.0[0], 1.0);
        assert!((s.background.0[3] - 128.0 / 255.0).abs() < 1e-12);
        assert_eq!(s.material.colour, Some(Rgb([0.0, 1.0, 0.0])));
        let json = serde_json::to_string(&s).unwrap();
        let back = SceneSpec::from_json(&json).unwrap();
        assert_eq!(back, s);
    }
}
