//! A study's methods: the thesis's four presets, and methods of one's own.
//!
//! A method is a name and a definition. The definition is either a preset
//! (`"ghosting"`) or an object holding only the appearance fields of a scene spec that
//! fit any model ([`OwnMethod`]): no model, camera, labels or per-mesh settings, since
//! those belong to one scene. A study package stores an own method *resolved*, every
//! default filled in ([`OwnMethod::resolve`]), so that it renders the same in any later
//! version; its stimuli's hashes cover the whole definition, since the definition is
//! written into the stimulus's spec ([`StudyMethod::apply`]).
//!
//! A preset is still applied as `"method": "ghosting"` in the stimulus's spec, so the
//! presets' stimuli keep the hashes they had before methods of one's own existed.

use serde::de::{self, Deserializer};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};

use crate::effects::expr::OpacityExpr;
use crate::error::RenderError;
use crate::spec::{ColourSpec, EdgesSpec, LayersSpec, MaterialSpec, Method, SceneSpec, ShadingSpec};

/// Why a method's definition is refused: the field's path within the definition
/// (`opacity`, `shading.ambient`) and what is wrong with it.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct MethodError {
    pub path: String,
    pub message: String,
}

impl MethodError {
    fn new(path: impl Into<String>, message: impl Into<String>) -> MethodError {
        MethodError {
            path: path.into(),
            message: message.into(),
        }
    }
}

impl From<RenderError> for MethodError {
    fn from(e: RenderError) -> MethodError {
        match e {
            RenderError::Spec { path, message } => MethodError { path, message },
            other => MethodError::new("(method)", other.to_string()),
        }
    }
}

type Result<T> = std::result::Result<T, MethodError>;

/// Longest name of a study's method.
pub const MAX_METHOD_NAME: usize = 40;

/// The layer budget an own method gets when it names none: the scene spec's default.
/// A preset's `1 + labels` budget (opaque, labels-over) depends on the scene's labels,
/// which a definition that fits any scene cannot know, so `from` does not carry it.
/// With opacity 1 everywhere any budget of at least `1 + labels` gives the same image.
pub const OWN_METHOD_LAYERS: u32 = 16;

/// A method of one's own: a name, a description and the appearance fields of a scene
/// spec. Before [`resolve`](Self::resolve) every field but the name may be absent;
/// after it, all are filled in (`edges` and `colour` stay absent when they are off).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OwnMethod {
    pub name: String,
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub description: String,
    /// The preset it started from: what it takes where it says nothing (kept as
    /// provenance once resolved).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from: Option<Method>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub opacity: Option<OpacityExpr>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shading: Option<ShadingSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub layers: Option<LayersSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels_on_top: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selective_transparency: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub edges: Option<EdgesSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none", alias = "color")]
    pub colour: Option<ColourSpec>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub material: Option<MaterialSpec>,
}

/// Whether `name` may name a study's method: 1–[`MAX_METHOD_NAME`] characters of
/// `[a-z0-9-]`, and not a preset's name (one name must mean one appearance).
pub fn check_method_name(name: &str) -> Result<()> {
    let ok = (1..=MAX_METHOD_NAME).contains(&name.len())
        && name
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
    if !ok {
        return Err(MethodError::new(
            "name",
            format!("a method's name is 1–{MAX_METHOD_NAME} characters of a–z, 0–9 and -, got {name:?}"),
        ));
    }
    if Method::ALL.iter().any(|m| m.name() == name) {
        return Err(MethodError::new(
            "name",
            format!("{name:?} is a preset's name: write the preset as \"{name}\", or name the method otherwise"),
        ));
    }
    Ok(())
}

impl OwnMethod {
    /// Every field filled in, from `from`'s preset where one is named, else from the
    /// scene spec's defaults; then checked as a scene spec's fields are.
    pub fn resolve(&self) -> Result<OwnMethod> {
        check_method_name(&self.name)?;
        let preset = self.from;
        let layers = {
            let mut l = self.layers.clone().unwrap_or_default();
            l.max = Some(l.max.unwrap_or(OWN_METHOD_LAYERS));
            l
        };
        let resolved = OwnMethod {
            name: self.name.clone(),
            description: self.description.clone(),
            from: preset,
            opacity: Some(
                self.opacity
                    .clone()
                    .unwrap_or_else(|| preset.map_or_else(OpacityExpr::base, Method::opacity)),
            ),
            shading: Some(
                self.shading
                    .clone()
                    .unwrap_or_else(|| preset.map_or_else(ShadingSpec::default, Method::shading)),
            ),
            layers: Some(layers),
            labels_on_top: Some(
                self.labels_on_top
                    .unwrap_or_else(|| preset.is_some_and(Method::labels_on_top)),
            ),
            selective_transparency: Some(self.selective_transparency.unwrap_or(false)),
            edges: self.edges.clone(),
            colour: self.colour.clone(),
            material: Some(self.material.clone().unwrap_or_default()),
        };
        if resolved.description.chars().count() > 2_000 || resolved.description.contains('\0') {
            return Err(MethodError::new("description", "at most 2000 characters, without NUL"));
        }
        // The spec parser's checks, on a scene that is nothing but this appearance.
        let mut probe: SceneSpec =
            serde_json::from_value(serde_json::json!({"model": "probe.obj"})).expect("a minimal spec parses");
        StudyMethod::Own(resolved.clone()).apply(&mut probe);
        probe.validate()?;
        Ok(resolved)
    }

    /// The appearance fields of a scene spec, as an own method named `name` (what the
    /// studio saves becomes a study's method this way). Model, size, camera, labels,
    /// lights, background and per-mesh settings are left behind: they are the scene's.
    pub fn from_spec(name: &str, description: &str, spec: &SceneSpec) -> Result<OwnMethod> {
        OwnMethod {
            name: name.to_string(),
            description: description.to_string(),
            from: spec.method,
            opacity: spec.opacity.clone(),
            shading: spec.shading.clone(),
            layers: Some(spec.layers.clone()),
            labels_on_top: spec.labels_on_top,
            selective_transparency: Some(spec.selective_transparency),
            edges: spec.edges.clone(),
            colour: spec.colour.clone(),
            material: Some(spec.material.clone()),
        }
        .resolve()
    }
}

/// One level of a study's between-subject factor.
// A study has at most 16 methods: the preset variant's unused bytes cost nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug, PartialEq)]
pub enum StudyMethod {
    /// One of the thesis's four, written as its name.
    Preset(Method),
    /// A method of one's own, written as an object.
    Own(OwnMethod),
}

impl From<Method> for StudyMethod {
    fn from(m: Method) -> Self {
        StudyMethod::Preset(m)
    }
}

impl StudyMethod {
    /// The thesis's four presets, in its order.
    pub fn presets() -> Vec<StudyMethod> {
        Method::ALL.into_iter().map(StudyMethod::Preset).collect()
    }

    /// The name that results, the CSV and `analyze` use.
    pub fn name(&self) -> &str {
        match self {
            StudyMethod::Preset(m) => m.name(),
            StudyMethod::Own(o) => &o.name,
        }
    }

    pub fn preset(&self) -> Option<Method> {
        match self {
            StudyMethod::Preset(m) => Some(*m),
            StudyMethod::Own(_) => None,
        }
    }

    /// Writes the method into a method-less scene spec: a preset as `method`, an own
    /// method as the fields it sets (replacing the scene's, per-mesh settings kept).
    pub fn apply(&self, spec: &mut SceneSpec) {
        match self {
            StudyMethod::Preset(m) => spec.method = Some(*m),
            StudyMethod::Own(o) => {
                spec.method = None;
                spec.opacity = o.opacity.clone();
                spec.shading = o.shading.clone();
                if let Some(l) = &o.layers {
                    spec.layers = l.clone();
                }
                spec.labels_on_top = o.labels_on_top;
                spec.selective_transparency = o.selective_transparency.unwrap_or(false);
                spec.edges = o.edges.clone();
                spec.colour = o.colour.clone();
                if let Some(m) = &o.material {
                    spec.material = m.clone();
                }
            }
        }
    }

    /// `spec` with the method applied.
    pub fn applied(&self, spec: &SceneSpec) -> SceneSpec {
        let mut s = spec.clone();
        self.apply(&mut s);
        s
    }

    /// The method resolved (an own method's defaults filled in, checked).
    pub fn resolve(&self) -> Result<StudyMethod> {
        match self {
            StudyMethod::Preset(m) => Ok(StudyMethod::Preset(*m)),
            StudyMethod::Own(o) => Ok(StudyMethod::Own(o.resolve()?)),
        }
    }

    /// The opacity expression every sample gets (before per-mesh base opacity).
    pub fn opacity(&self) -> OpacityExpr {
        match self {
            StudyMethod::Preset(m) => m.opacity(),
            StudyMethod::Own(o) => o.opacity.clone().unwrap_or_else(OpacityExpr::base),
        }
    }

    /// The layer budget in a scene with `labels` labels.
    pub fn max_layers(&self, labels: usize) -> u32 {
        match self {
            StudyMethod::Preset(m) => m.max_layers(labels),
            StudyMethod::Own(o) => o.layers.as_ref().and_then(|l| l.max).unwrap_or(OWN_METHOD_LAYERS),
        }
    }

    pub fn labels_on_top(&self) -> bool {
        match self {
            StudyMethod::Preset(m) => m.labels_on_top(),
            StudyMethod::Own(o) => o.labels_on_top.unwrap_or(false),
        }
    }

    /// Every sample opaque and depth-tested, with room for the surface behind each
    /// label: opacity 1 everywhere, labels not on top, and at least `1 + labels`
    /// layers. Such a method shows what `opaque` shows; the generator's demands on its
    /// labels follow from this (see docs/generator.md).
    pub fn is_opaque(&self, labels: usize) -> bool {
        matches!(self.opacity(), OpacityExpr::Constant(a) if a == 1.0)
            && !self.labels_on_top()
            && self.max_layers(labels) as usize > labels
    }

    /// Parses one method from JSON: a preset's name, or an own method's object,
    /// resolved and checked. Errors carry the field's path (`opacity: …`).
    pub fn from_value(v: &serde_json::Value) -> Result<StudyMethod> {
        match v {
            serde_json::Value::String(s) => serde_json::from_value::<Method>(v.clone())
                .map(StudyMethod::Preset)
                .map_err(|_| {
                    MethodError::new(
                        "(method)",
                        format!(
                            "{s:?} is not a preset (labels-over, classic, ghosting, opaque); a method of one's own is an object"
                        ),
                    )
                }),
            serde_json::Value::Object(_) => {
                let own: OwnMethod = serde_path_to_error::deserialize(v.clone()).map_err(|e| {
                    let path = e.path().to_string();
                    let path = if path == "." { "(method)".to_string() } else { path };
                    MethodError::new(path, e.into_inner().to_string())
                })?;
                Ok(StudyMethod::Own(own.resolve()?))
            }
            _ => Err(MethodError::new(
                "(method)",
                "a method is a preset's name or an object with a \"name\"",
            )),
        }
    }
}

impl Serialize for StudyMethod {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            StudyMethod::Preset(m) => m.serialize(s),
            StudyMethod::Own(o) => o.serialize(s),
        }
    }
}

impl<'de> Deserialize<'de> for StudyMethod {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        let v = serde_json::Value::deserialize(d)?;
        StudyMethod::from_value(&v).map_err(de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(v: serde_json::Value) -> Result<StudyMethod> {
        StudyMethod::from_value(&v)
    }

    #[test]
    fn a_preset_is_its_name_and_applies_as_before() {
        let m = parse(serde_json::json!("ghosting")).unwrap();
        assert_eq!(m, StudyMethod::Preset(Method::Ghosting));
        assert_eq!(serde_json::to_value(&m).unwrap(), serde_json::json!("ghosting"));
        let mut spec = SceneSpec::from_json(r#"{"model": "m.obj"}"#).unwrap();
        m.apply(&mut spec);
        assert_eq!(spec.method, Some(Method::Ghosting));
        assert!(spec.opacity.is_none(), "a preset fills in at resolve time, as before");
    }

    #[test]
    fn an_own_method_resolves_every_default_and_round_trips() {
        let m = parse(serde_json::json!({"name": "soft", "from": "ghosting", "edges": {}})).unwrap();
        let StudyMethod::Own(o) = &m else { panic!() };
        assert_eq!(o.opacity, Some(Method::Ghosting.opacity()));
        assert_eq!(o.shading, Some(Method::Ghosting.shading()));
        assert_eq!(o.layers.as_ref().unwrap().max, Some(OWN_METHOD_LAYERS));
        assert_eq!(o.labels_on_top, Some(false));
        assert_eq!(o.selective_transparency, Some(false));
        assert_eq!(o.material, Some(MaterialSpec::default()));
        assert!(o.edges.is_some() && o.colour.is_none());
        let text = serde_json::to_value(&m).unwrap();
        assert_eq!(parse(text.clone()).unwrap(), m, "resolving is idempotent");
        assert!(text.get("opacity").is_some() && text.get("shading").is_some());
    }

    #[test]
    fn names_are_checked_and_presets_names_refused() {
        for bad in ["", "Ghost", "a b", "ghosting", "opaque", &"x".repeat(41), "é"] {
            let e = parse(serde_json::json!({"name": bad})).unwrap_err().to_string();
            assert!(e.contains("name"), "{bad:?}: {e}");
        }
        assert!(parse(serde_json::json!({"name": "x".repeat(40)})).is_ok());
        assert!(parse(serde_json::json!({"name": "0-a"})).is_ok());
    }

    #[test]
    fn bad_definitions_name_their_field() {
        let e = parse(serde_json::json!({"name": "a", "opacity": "nosuchcue"}))
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("opacity"), "{e}");
        let e = parse(serde_json::json!({"name": "a", "shading": {"model": "phong", "ambient": 2}}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("shading.ambient"), "{e}");
        let e = parse(serde_json::json!({"name": "a", "layers": {"max": 0}}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("layers.max"), "{e}");
        let e = parse(serde_json::json!({"name": "a", "model": "x.obj"}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("model"), "a method has no model: {e}");
        let e = parse(serde_json::json!({"name": "a", "meshes": {}}))
            .unwrap_err()
            .to_string();
        assert!(e.contains("meshes"), "{e}");
        assert!(
            parse(serde_json::json!("nosuch"))
                .unwrap_err()
                .to_string()
                .contains("not a preset")
        );
        assert!(parse(serde_json::json!(3)).is_err());
    }

    #[test]
    fn opaque_is_opacity_one_depth_tested_with_room_for_labels() {
        assert!(StudyMethod::Preset(Method::Opaque).is_opaque(1));
        assert!(StudyMethod::Preset(Method::Opaque).is_opaque(2));
        for m in [Method::Classic, Method::Ghosting, Method::LabelsOver] {
            assert!(!StudyMethod::Preset(m).is_opaque(2), "{m:?}");
        }
        let own = |v| parse(v).unwrap();
        assert!(own(serde_json::json!({"name": "o", "opacity": 1})).is_opaque(2));
        assert!(own(serde_json::json!({"name": "o", "from": "opaque"})).is_opaque(2));
        assert!(!own(serde_json::json!({"name": "o", "opacity": 1, "layers": {"max": 2}})).is_opaque(2));
        assert!(own(serde_json::json!({"name": "o", "opacity": 1, "layers": {"max": 3}})).is_opaque(2));
        assert!(!own(serde_json::json!({"name": "o", "opacity": 0.999})).is_opaque(1));
        assert!(!own(serde_json::json!({"name": "o", "from": "labels-over"})).is_opaque(1));
    }

    #[test]
    fn the_studio_spec_becomes_a_method_without_its_scene() {
        let spec = SceneSpec::from_json(
            r#"{"model": "m.obj", "camera": {"yaw_deg": 30}, "opacity": "fog(dP=2)",
                "labels": [{"text": "A", "position": [0,0,0], "height": 0.1}],
                "meshes": {"x": {"opacity": 0.2}}, "edges": {}}"#,
        )
        .unwrap();
        let o = OwnMethod::from_spec("mine", "", &spec).unwrap();
        let json = serde_json::to_value(&o).unwrap();
        for scene_field in ["model", "camera", "labels", "meshes", "size"] {
            assert!(json.get(scene_field).is_none(), "{scene_field}");
        }
        assert!(o.edges.is_some());
        let applied = StudyMethod::Own(o).applied(&SceneSpec::from_json(r#"{"model": "n.obj"}"#).unwrap());
        assert_eq!(applied.opacity, spec.opacity);
        assert_eq!(applied.model, "n.obj");
    }
}
