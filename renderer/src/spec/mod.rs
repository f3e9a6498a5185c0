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

mod camera;
mod colour;
mod material;
mod method;
mod validate;

pub use camera::*;
pub use colour::*;
pub use material::*;
pub use method::*;
use validate::*;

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
