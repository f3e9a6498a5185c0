//! The study package: `study.json`, the file a study is created from and exported to.
//!
//! Its scenes keep the spirit of the thesis's format (sec. 2.6.1: `id`, `modelName`,
//! `normalMap`, `methods`, `gaugePosition`, `leftText`, `rightText`, `closer`) and add
//! what Diaphane needs to render and score them: the full scene spec (without a
//! method: the server renders each method from it on demand), the task, and the exact
//! ground truth. Field order is fixed by the structs and numbers print in their
//! shortest round-trip form, so equal packages are equal bytes.

use std::collections::BTreeMap;

use diaphane_renderer::SceneSpec;
use diaphane_renderer::StudyMethod;
use serde::{Deserialize, Serialize};

use crate::error::{GenerateError, Result};
use crate::recipe::Recipe;

/// `format` of every package this version writes and reads.
pub const FORMAT: &str = "diaphane-study/1";

/// Largest `study.json` an import reads (a package with thousands of scenes is far
/// smaller).
pub const MAX_PACKAGE_BYTES: usize = 64 << 20;

/// A study's title: 1 to this many characters, as the dashboard's settings allow.
pub const MAX_TITLE_CHARS: usize = 200;
/// Methods of a package, each listed once (the between-subject factor's levels).
pub const MAX_METHODS: usize = 16;
/// Methods are unique by name, and each is resolved (a package written by hand, or by
/// an older version, gets the same check as a recipe).
pub fn check_methods(methods: &[StudyMethod]) -> std::result::Result<(), String> {
    if methods.is_empty() || methods.len() > MAX_METHODS {
        return Err(format!("methods: give 1–{MAX_METHODS} methods, got {}", methods.len()));
    }
    for (i, m) in methods.iter().enumerate() {
        if methods[..i].iter().any(|o| o.name() == m.name()) {
            return Err(format!("methods[{i}]: {:?} is listed twice", m.name()));
        }
        match m.resolve() {
            Ok(r) if &r == m => {}
            Ok(_) => {
                return Err(format!(
                    "methods[{i}] ({}): not resolved; every default must be filled in",
                    m.name()
                ));
            }
            Err(e) => return Err(format!("methods[{i}].{e}")),
        }
    }
    Ok(())
}

/// Scenes of a package, practice included. Import renders every scene in every method
/// to check its labels, so this bounds what one upload costs the server.
pub const MAX_SCENES: usize = 1024;
/// Text trials of a package.
pub const MAX_TEXT_TRIALS: usize = 1024;

/// A title that [`check_title`] refuses; says what a title may be.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BadTitle {
    /// The title's length in characters.
    pub chars: usize,
}

impl std::fmt::Display for BadTitle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the title must have 1–{MAX_TITLE_CHARS} characters, not all spaces, and no control characters (it has {})",
            self.chars
        )
    }
}

impl std::error::Error for BadTitle {}

/// A title as a study may have it: 1–[`MAX_TITLE_CHARS`] characters, not all space,
/// no control characters.
pub fn check_title(title: &str) -> std::result::Result<(), BadTitle> {
    let chars = title.chars().count();
    if title.trim().is_empty() || chars > MAX_TITLE_CHARS || title.chars().any(char::is_control) {
        return Err(BadTitle { chars });
    }
    Ok(())
}

/// The path of the first string (or key) in `value` that holds a NUL character: text
/// with NUL cannot be stored (Postgres refuses it) and is never meant.
pub fn nul_at(value: &serde_json::Value) -> Option<String> {
    use serde_json::Value;
    fn walk(v: &Value, path: &mut String) -> bool {
        match v {
            Value::String(s) => s.contains('\0'),
            Value::Array(items) => items.iter().enumerate().any(|(i, item)| {
                let len = path.len();
                path.push_str(&format!("[{i}]"));
                let found = walk(item, path);
                if !found {
                    path.truncate(len);
                }
                found
            }),
            Value::Object(map) => map.iter().any(|(k, item)| {
                let len = path.len();
                if !path.is_empty() {
                    path.push('.');
                }
                path.push_str(k);
                let found = k.contains('\0') || walk(item, path);
                if !found {
                    path.truncate(len);
                }
                found
            }),
            _ => false,
        }
    }
    let mut path = String::new();
    walk(value, &mut path).then(|| if path.is_empty() { ".".into() } else { path })
}

/// The lists of a package whose length bounds what reading it costs, with their
/// limits: counted by [`census`] before the package is parsed.
const COUNTED: [(&str, usize); 4] = [
    ("scenes", MAX_SCENES),
    ("text_trials", MAX_TEXT_TRIALS),
    ("methods", MAX_METHODS),
    ("models", crate::recipe::MAX_MODELS),
];

/// A cheap pre-scan of a package's text: walks the JSON without keeping any of it
/// (serde's `IgnoredAny`) and counts the top-level lists of [`COUNTED`], stopping at the
/// first one over its limit. Parsing a package builds a `Value` and then the structs,
/// several times the text's size (a 30 MB package of 15,337 scenes took the server from
/// 606 to 940 MB before its count was checked); this reads it in constant memory, so
/// an oversized package is refused before any of that. Malformed JSON passes here and is
/// reported by the parse, with its path.
fn census(text: &str) -> std::result::Result<(), String> {
    use serde::de::{self, Deserializer, IgnoredAny, MapAccess, SeqAccess, Visitor};

    struct Counted(&'static str, usize);
    impl<'de> de::DeserializeSeed<'de> for Counted {
        type Value = ();
        fn deserialize<D: Deserializer<'de>>(self, d: D) -> std::result::Result<(), D::Error> {
            d.deserialize_any(self)
        }
    }
    impl<'de> Visitor<'de> for Counted {
        type Value = ();
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "a list")
        }
        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> std::result::Result<(), A::Error> {
            let mut n = 0usize;
            while seq.next_element::<IgnoredAny>()?.is_some() {
                n += 1;
                if n > self.1 {
                    return Err(de::Error::custom(format!(
                        "{}: at most {}, and this package has more (counting stopped at {n})",
                        self.0, self.1
                    )));
                }
            }
            Ok(())
        }
        // Not a list: the parse says what is wrong with it.
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<(), A::Error> {
            while map.next_entry::<IgnoredAny, IgnoredAny>()?.is_some() {}
            Ok(())
        }
        fn visit_bool<E>(self, _: bool) -> std::result::Result<(), E> {
            Ok(())
        }
        fn visit_i64<E>(self, _: i64) -> std::result::Result<(), E> {
            Ok(())
        }
        fn visit_u64<E>(self, _: u64) -> std::result::Result<(), E> {
            Ok(())
        }
        fn visit_f64<E>(self, _: f64) -> std::result::Result<(), E> {
            Ok(())
        }
        fn visit_str<E>(self, _: &str) -> std::result::Result<(), E> {
            Ok(())
        }
        fn visit_unit<E>(self) -> std::result::Result<(), E> {
            Ok(())
        }
    }

    struct Top;
    impl<'de> Visitor<'de> for Top {
        type Value = ();
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            write!(f, "a study package (a JSON object)")
        }
        fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> std::result::Result<(), A::Error> {
            while let Some(key) = map.next_key::<std::borrow::Cow<'de, str>>()? {
                match COUNTED.iter().find(|(name, _)| *name == key.as_ref()) {
                    Some(&(name, limit)) => map.next_value_seed(Counted(name, limit))?,
                    None => {
                        map.next_value::<IgnoredAny>()?;
                    }
                }
            }
            Ok(())
        }
    }

    let mut d = serde_json::Deserializer::from_str(text);
    match d.deserialize_map(Top) {
        Err(e) if !e.is_syntax() && !e.is_eof() && e.to_string().contains("counting stopped") => {
            // The message without serde_json's " at line … column …": the count says where.
            let m = e.to_string();
            Err(m.split(" at line ").next().unwrap_or(&m).to_string())
        }
        _ => Ok(()),
    }
}

/// Why JSON text did not parse as a package or recipe.
#[derive(Debug, thiserror::Error)]
pub enum JsonError {
    #[error("{0}")]
    Syntax(serde_json::Error),
    #[error("at {path}: text must not contain the NUL character")]
    Nul { path: String },
    #[error("at {path}: {source}")]
    Field { path: String, source: serde_json::Error },
}

/// Parses JSON text into `T` with the path of what is wrong, refusing NUL anywhere.
pub(crate) fn parse_checked<T: serde::de::DeserializeOwned>(text: &str) -> std::result::Result<T, JsonError> {
    let value: serde_json::Value = serde_json::from_str(text).map_err(JsonError::Syntax)?;
    if let Some(path) = nul_at(&value) {
        return Err(JsonError::Nul { path });
    }
    serde_path_to_error::deserialize(value).map_err(|e| JsonError::Field {
        path: e.path().to_string(),
        source: e.into_inner(),
    })
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyPackage {
    pub format: String,
    /// Short name for URLs (`/s/{slug}`): lower-case letters, digits and dashes.
    pub slug: String,
    pub title: String,
    /// The Diaphane version and the recipe that made the package.
    pub generator: GeneratorInfo,
    pub models: Vec<ModelInfo>,
    /// The methods (levels of the between-subject factor), in presentation order of
    /// the Latin-square rows' method index: a preset by name, a method of one's own
    /// as its resolved definition (every default filled in).
    pub methods: Vec<StudyMethod>,
    pub scenes: Vec<PackageScene>,
    pub text_trials: Vec<TextTrial>,
    /// Scenes that could not be made fair (only with `skip_unfair`; otherwise the
    /// generator fails instead).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<Rejection>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GeneratorInfo {
    pub diaphane: String,
    pub recipe: Recipe,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelInfo {
    /// The model's name in the package (`modelName` of its scenes): the file's stem.
    pub name: String,
    /// The OBJ file, relative to the model root.
    pub file: String,
    /// blake3 of the file's bytes when the package was made.
    pub blake3: String,
    pub triangles: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Task {
    Shape,
    Depth,
    /// A label placed on its own for the text task (`text_task: "fresh"`): no trial of
    /// its own, shown only through the text trial that names it.
    Text,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Side {
    Left,
    Right,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct View {
    pub yaw_deg: f64,
    pub pitch_deg: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, rename_all = "camelCase")]
pub struct PackageScene {
    pub id: String,
    pub task: Task,
    /// A practice scene (shown after the task's instructions, not scored).
    pub practice: bool,
    pub model_name: String,
    pub view: View,
    /// The scene without a method; each method's stimulus is this spec with `method`
    /// set.
    pub spec: SceneSpec,
    /// Method name → pre-rendered composite, relative to the package (present only
    /// when the package was made with images).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub methods: BTreeMap<String, String>,
    /// The first surface's normals (thesis `normalMap`), when rendered.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal_map: Option<String>,
    /// Gauge positions in pixels (column, row from the top left); the gauge sits at
    /// the pixel's centre. Shape scenes only.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gauge_position: Vec<Pixel>,
    /// Depth scenes: the texts of the label on the left and on the right of the
    /// screen, and which of the two is closer to the model's visible surface.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub left_text: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right_text: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub closer: Option<Side>,
    pub truth: Truth,
    /// An attention check (a catch trial): not a condition of the study, scored like a
    /// trial, reported apart and left out of the analysis. Its answer is what its
    /// `instruction` asks for: the gauge pointing at the viewer (truth normal
    /// `[0, 0, 1]`), or the label it names (`closer`).
    #[serde(default, skip_serializing_if = "std::ops::Not::not", rename = "attention_check")]
    pub attention_check: bool,
    /// Attention checks: the instruction written on the stimulus.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instruction: Option<String>,
    /// Attention checks: shown after this many of its part's test trials (at least 1: a
    /// check never opens a part).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub after_trials: Option<u32>,
}

/// Longest instruction an attention check may write on its stimulus.
pub const MAX_INSTRUCTION_CHARS: usize = 120;

/// Test trials (not practice, not attention checks) of a task: what an attention
/// check's `after_trials` counts.
pub fn test_trials_of(scenes: &[PackageScene], task: Task) -> usize {
    scenes
        .iter()
        .filter(|s| !s.practice && !s.attention_check && s.task == task)
        .map(|s| match s.task {
            Task::Shape => s.truth.gauges.len(),
            Task::Depth => 1,
            Task::Text => 0,
        })
        .sum()
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pixel {
    pub x: u32,
    pub y: u32,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub gauges: Vec<GaugeTruth>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<LabelTruth>,
}

/// The exact answer at a gauge point, from the reference ray caster.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GaugeTruth {
    pub x: u32,
    pub y: u32,
    /// Unit view-space normal (+x right, +y up, +z towards the viewer).
    pub normal: [f64; 3],
    /// Thesis eq. 2.13 and 2.12, in degrees.
    pub slant_deg: f64,
    pub tilt_deg: f64,
    /// View depth of the surface point (fitted units: the model's bounding sphere has
    /// radius 1).
    pub depth: f64,
    /// Distance in pixels to the nearest outline, occluding contour or image border.
    pub edge_distance_px: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LabelTruth {
    pub text: String,
    /// Depth scenes: which side of the screen the label is on; absent for the label of
    /// a shape scene (the one its text trial asks for).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub side: Option<Side>,
    /// The pixel the label is centred on.
    pub anchor: Pixel,
    /// Screen-space box [x_min, y_min, x_max, y_max] in pixels.
    pub bbox: [f64; 4],
    pub screen_height_px: f64,
    /// View depth of the label and of the model's visible surface under its centre.
    pub depth: f64,
    pub surface_depth: f64,
    /// |depth − surface_depth|: the distance the depth task asks about.
    pub surface_distance: f64,
    /// How the label looks in each method's stimulus (method name → share of its
    /// lettering seen and its contrast), as the generator measured it and `study import`
    /// measures again (`visibility`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub looks: crate::visibility::Looks,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextTrial {
    pub id: String,
    /// The scene whose label the participant retypes.
    pub scene: String,
    pub text: String,
    /// A depth scene's label (`text_task: "thesis"`): which of its two is asked for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub side: Option<Side>,
    /// The text task's practice trial (shown after its instructions, not scored).
    pub practice: bool,
}

/// A scene the generator could not make fair, and why.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rejection {
    pub scene: String,
    pub reason: String,
}

impl StudyPackage {
    /// The canonical bytes of `study.json`: pretty-printed, with a final newline.
    pub fn to_json_bytes(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec_pretty(self).expect("a package always serialises");
        v.push(b'\n');
        v
    }

    /// Parses and checks a package (an import): format, slug, unique ids, every scene
    /// spec valid, every answer consistent with its scene.
    pub fn from_json(text: &str) -> Result<StudyPackage> {
        if text.len() > MAX_PACKAGE_BYTES {
            return Err(GenerateError::Package(format!(
                "study.json is {} bytes; at most {MAX_PACKAGE_BYTES}",
                text.len()
            )));
        }
        census(text).map_err(GenerateError::Package)?;
        let package: StudyPackage = parse_checked(text).map_err(|e| GenerateError::Package(e.to_string()))?;
        package.check()?;
        Ok(package)
    }

    /// Trials a participant answers outside practice and attention checks: a gauge of a
    /// shape scene, a depth scene, a text trial.
    pub fn trials_outside_practice(&self) -> usize {
        test_trials_of(&self.scenes, Task::Shape)
            + test_trials_of(&self.scenes, Task::Depth)
            + self.text_trials.iter().filter(|t| !t.practice).count()
    }

    pub fn check(&self) -> Result<()> {
        let bad = |m: String| Err(GenerateError::Package(m));
        // The recipe's fairness rules are what import re-checks every scene against:
        // they must be valid rules, not switched off.
        self.generator
            .recipe
            .validate()
            .map_err(|e| GenerateError::Package(format!("generator.recipe: {e}")))?;
        if self.format != FORMAT {
            return bad(format!("format is {:?}; this Diaphane reads {FORMAT:?}", self.format));
        }
        check_slug(&self.slug)?;
        check_title(&self.title).map_err(|e| GenerateError::Package(format!("title: {e}")))?;
        if self.methods.is_empty() || self.methods.len() > MAX_METHODS {
            return bad(format!(
                "methods: give 1–{MAX_METHODS} methods, got {}",
                self.methods.len()
            ));
        }
        check_methods(&self.methods).map_err(GenerateError::Package)?;
        if self.models.is_empty() || self.models.len() > crate::recipe::MAX_MODELS {
            return bad(format!(
                "models: give 1–{} models, got {}",
                crate::recipe::MAX_MODELS,
                self.models.len()
            ));
        }
        for (i, m) in self.models.iter().enumerate() {
            if self.models[..i].iter().any(|o| o.name == m.name) {
                return bad(format!("models[{i}]: the name {:?} is used twice", m.name));
            }
        }
        if self.scenes.len() > MAX_SCENES {
            return bad(format!("scenes: at most {MAX_SCENES}, got {}", self.scenes.len()));
        }
        if self.text_trials.len() > MAX_TEXT_TRIALS {
            return bad(format!(
                "text_trials: at most {MAX_TEXT_TRIALS}, got {}",
                self.text_trials.len()
            ));
        }
        for m in &self.models {
            let mut views: Vec<(f64, f64)> = Vec::new();
            for s in self.scenes.iter().filter(|s| s.model_name == m.name) {
                let v = (s.view.yaw_deg, s.view.pitch_deg);
                if !views.contains(&v) {
                    views.push(v);
                }
            }
            // The recipe's views, and the practice view.
            let most = crate::recipe::MAX_VIEWS as usize + 1;
            if views.len() > most {
                return bad(format!(
                    "scenes: model {:?} is seen from {} views; at most {most}",
                    m.name,
                    views.len()
                ));
            }
        }
        if self.trials_outside_practice() == 0 {
            return bad(
                "scenes: the package has no trial outside practice (a shape scene with gauges, a depth \
                 scene or a text trial); participants would finish without answering anything"
                    .into(),
            );
        }
        let mut ids = std::collections::BTreeSet::new();
        let models: std::collections::BTreeSet<&str> = self.models.iter().map(|m| m.name.as_str()).collect();
        for (i, s) in self.scenes.iter().enumerate() {
            let at = format!("scenes[{i}] ({})", s.id);
            if !ids.insert(s.id.as_str()) {
                return bad(format!("{at}: the id is used twice"));
            }
            if !models.contains(s.model_name.as_str()) {
                return bad(format!("{at}: modelName {:?} is not among the models", s.model_name));
            }
            s.spec
                .validate()
                .map_err(|e| GenerateError::Package(format!("{at}.spec: {e}")))?;
            let [w, h] = s.spec.size;
            let side = crate::recipe::MAX_SIDE;
            if w > side || h > side {
                return bad(format!("{at}.spec.size: each side at most {side}, got [{w}, {h}]"));
            }
            if s.gauge_position.len() > crate::recipe::MAX_GAUGES as usize {
                return bad(format!(
                    "{at}: at most {} gauges, got {}",
                    crate::recipe::MAX_GAUGES,
                    s.gauge_position.len()
                ));
            }
            if s.spec.method.is_some() {
                return bad(format!(
                    "{at}.spec: must not set a method (each method is applied to it)"
                ));
            }
            check_attention(s, &self.scenes).map_err(|m| GenerateError::Package(format!("{at}: {m}")))?;
            match s.task {
                Task::Shape => {
                    if s.gauge_position.is_empty() || s.gauge_position.len() != s.truth.gauges.len() {
                        return bad(format!(
                            "{at}: a shape scene needs gauge positions, each with its truth"
                        ));
                    }
                    for (p, t) in s.gauge_position.iter().zip(&s.truth.gauges) {
                        let [w, h] = s.spec.size;
                        if p.x >= w || p.y >= h || (p.x, p.y) != (t.x, t.y) {
                            return bad(format!(
                                "{at}: gauge ({}, {}) is outside the image or disagrees with its truth",
                                p.x, p.y
                            ));
                        }
                        let n = t.normal;
                        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                        if !((len - 1.0).abs() < 1e-6) || !(n[2] > 0.0) {
                            return bad(format!(
                                "{at}: the normal at ({}, {}) is not a unit vector facing the viewer",
                                p.x, p.y
                            ));
                        }
                    }
                }
                Task::Depth => {
                    let (Some(l), Some(r), Some(c)) = (&s.left_text, &s.right_text, s.closer) else {
                        return bad(format!("{at}: a depth scene needs leftText, rightText and closer"));
                    };
                    let side = |sd: Side| s.truth.labels.iter().find(|t| t.side == Some(sd));
                    let (Some(lt), Some(rt)) = (side(Side::Left), side(Side::Right)) else {
                        return bad(format!("{at}: the truth needs a left and a right label"));
                    };
                    if &lt.text != l || &rt.text != r {
                        return bad(format!("{at}: leftText/rightText disagree with the labels' truth"));
                    }
                    let truly = if lt.surface_distance < rt.surface_distance {
                        Side::Left
                    } else {
                        Side::Right
                    };
                    if lt.surface_distance == rt.surface_distance || truly != c {
                        return bad(format!("{at}: closer is {c:?} but the labels' distances say otherwise"));
                    }
                }
                Task::Text => {
                    if s.attention_check
                        || !s.gauge_position.is_empty()
                        || !s.truth.gauges.is_empty()
                        || s.truth.labels.len() != 1
                        || s.truth.labels[0].side.is_some()
                        || s.left_text.is_some()
                        || s.right_text.is_some()
                    {
                        return bad(format!(
                            "{at}: a text scene has one label (no side), no gauges, and is no attention check"
                        ));
                    }
                    if !self.text_trials.iter().any(|t| t.scene == s.id) {
                        return bad(format!(
                            "{at}: a text scene is shown only through a text trial, and none names it"
                        ));
                    }
                }
            }
        }
        for (i, t) in self.text_trials.iter().enumerate() {
            let Some(scene) = self.scenes.iter().find(|s| s.id == t.scene) else {
                return bad(format!("text_trials[{i}]: no scene {:?}", t.scene));
            };
            if !scene.spec.labels.iter().any(|l| l.text == t.text) {
                return bad(format!(
                    "text_trials[{i}]: scene {:?} has no label {:?}",
                    t.scene, t.text
                ));
            }
            // A depth scene shows two labels: the trial says which one it asks for, and
            // it is that one.
            let asked = match (scene.task, t.side) {
                (Task::Depth, Some(side)) => scene
                    .truth
                    .labels
                    .iter()
                    .any(|l| l.side == Some(side) && l.text == t.text),
                (Task::Depth, None) => false,
                (_, Some(_)) => false,
                (_, None) => true,
            };
            if !asked {
                return bad(format!(
                    "text_trials[{i}]: a depth scene's label is asked for by its side (left or right), and only there"
                ));
            }
            // A text scene is made for its trial: they agree on being practice. (Text
            // trials on shape scenes are left as packages before text scenes had them.)
            if scene.task == Task::Text && t.practice != scene.practice {
                return bad(format!(
                    "text_trials[{i}]: a practice text trial shows a practice scene, and only it"
                ));
            }
        }
        Ok(())
    }
}

/// What an attention check must be, and what other scenes must not carry.
fn check_attention(s: &PackageScene, scenes: &[PackageScene]) -> std::result::Result<(), String> {
    if !s.attention_check {
        if s.instruction.is_some() || s.after_trials.is_some() {
            return Err("only an attention check has an instruction and after_trials".into());
        }
        return Ok(());
    }
    if s.practice {
        return Err("an attention check cannot be a practice scene".into());
    }
    let Some(text) = s.instruction.as_deref() else {
        return Err("an attention check needs the instruction written on its stimulus".into());
    };
    let chars = text.chars().count();
    if text.trim().is_empty() || chars > MAX_INSTRUCTION_CHARS || text.chars().any(char::is_control) {
        return Err(format!(
            "the instruction must have 1–{MAX_INSTRUCTION_CHARS} characters and no control characters"
        ));
    }
    let tests = test_trials_of(scenes, s.task);
    match s.after_trials {
        Some(k) if k >= 1 && k as usize <= tests => {}
        k => {
            return Err(format!(
                "after_trials must be 1–{tests} (a check never opens its part), got {k:?}"
            ));
        }
    }
    if s.task == Task::Shape
        && (s.truth.gauges.len() != 1 || s.truth.gauges[0].normal != [0.0, 0.0, 1.0] || !s.truth.labels.is_empty())
    {
        return Err("a shape attention check has one gauge, whose answer is [0, 0, 1], and no label".into());
    }
    Ok(())
}

/// A slug names a study in URLs and file names: 1–64 of `a-z`, `0-9`, `-`, starting
/// with a letter or digit.
pub fn check_slug(slug: &str) -> Result<()> {
    let ok = !slug.is_empty()
        && slug.len() <= 64
        && slug
            .bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-')
        && !slug.starts_with('-');
    if ok {
        Ok(())
    } else {
        Err(GenerateError::Package(format!(
            "slug {slug:?} must be 1–64 characters of a-z, 0-9 and '-', not starting with '-'"
        )))
    }
}

#[cfg(test)]
mod census_tests {
    use super::*;

    fn list(n: usize) -> String {
        format!("[{}]", vec!["{\"id\": \"x\"}"; n].join(","))
    }

    #[test]
    fn each_counted_list_is_refused_one_past_its_limit_and_not_at_it() {
        for (name, limit) in COUNTED {
            let at = format!("{{\"format\": \"x\", \"{name}\": {}}}", list(limit));
            assert_eq!(census(&at), Ok(()), "{name} at its limit");
            let over = format!(
                "{{\"format\": \"x\", \"{name}\": {}, \"title\": \"t\"}}",
                list(limit + 1)
            );
            let e = census(&over).unwrap_err();
            assert_eq!(
                e,
                format!(
                    "{name}: at most {limit}, and this package has more (counting stopped at {})",
                    limit + 1
                )
            );
            // And the import says so, before anything else.
            let e = StudyPackage::from_json(&over).unwrap_err().to_string();
            assert!(e.contains(&format!("{name}: at most {limit}")), "{e}");
        }
    }

    #[test]
    fn what_is_not_a_counted_list_is_left_to_the_parse() {
        for text in [
            "",
            "[]",
            "{",
            "{\"scenes\": 3}",
            "{\"scenes\": {\"a\": [1]}}",
            "{\"other\": [1, 2, 3]}",
            "nul",
        ] {
            assert_eq!(census(text), Ok(()), "{text:?}");
        }
        // A nested list of the same name is not the package's.
        let nested = format!("{{\"generator\": {{\"scenes\": {}}}}}", list(MAX_SCENES + 5));
        assert_eq!(census(&nested), Ok(()));
    }
}
