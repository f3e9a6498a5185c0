//! What to generate: the models, views and counts of a study package, the fairness
//! rules and the seed. `diaphane generate` builds one from its flags or reads it from
//! a file (the demo study's recipe is committed as `studies/demo/recipe.json`).

pub use diaphane_i18n::Language;
use diaphane_renderer::StudyMethod;
use serde::{Deserialize, Serialize};

use crate::error::{GenerateError, Result};
use crate::package::check_slug;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recipe {
    #[serde(default = "default_slug")]
    pub slug: String,
    #[serde(default = "default_title")]
    pub title: String,
    /// OBJ files relative to the model root.
    pub models: Vec<String>,
    /// Views per model, evenly spaced around the model's up axis.
    #[serde(default = "one")]
    pub views: u32,
    /// Gauge points per shape scene (one shape scene per model and view).
    #[serde(default = "four")]
    pub gauges: u32,
    /// Depth scenes (label pairs) per model and view.
    #[serde(default = "four")]
    pub label_pairs: u32,
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_size")]
    pub size: [u32; 2],
    /// The methods compared between subjects: presets by name, or methods of one's
    /// own as objects (`{"name", "from", "opacity", …}`: see docs/generator.md),
    /// resolved as they are read.
    #[serde(default = "default_methods")]
    pub methods: Vec<StudyMethod>,
    /// Model of the practice scenes; absent: the first model, from a view between the
    /// test views.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub practice_model: Option<String>,
    /// Elevation of every view (the thesis looked at its proteins from slightly above).
    #[serde(default = "default_pitch")]
    pub pitch_deg: f64,
    /// Magnification of every view (1 fits the model's bounding sphere into the
    /// image); a little more fills the image with a roundish model.
    #[serde(default = "default_zoom")]
    pub zoom: f64,
    #[serde(default)]
    pub fairness: Fairness,
    /// Attention checks per part (shape and depth), each at a random place after at
    /// least one of the part's test trials; 0: none.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub attention_checks: u32,
    /// Emit the fair scenes and list the others under `skipped`, instead of failing.
    #[serde(default)]
    pub skip_unfair: bool,
    /// How the text task is made ([`TextTask`]); absent: `fresh`. A package's recipe
    /// always states the mode it was made with.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text_task: Option<TextTask>,
    /// The language participants take the study in (`en`, the default, or `cs`; `en-XA`
    /// is the pseudo-locale for tests): the page's words, the attention checks'
    /// instructions and the text task's word list. One per package, since the labels are
    /// placed and checked for their words.
    #[serde(default, skip_serializing_if = "Language::is_english")]
    pub language: Language,
    /// Whether a typed answer may omit a label's diacritics (`zaba` for `žába`): on by
    /// default. The labels' marks are a few pixels at stimulus size, and the text task
    /// measures whether the word was read, not whether the participant's keyboard has
    /// a háček; a wrong or an added mark is an error either way. Fixed with the package,
    /// so that every participant's answers are scored by one rule.
    #[serde(default = "yes", skip_serializing_if = "is_true")]
    pub forgive_diacritics: bool,
}

fn yes() -> bool {
    true
}

fn is_true(b: &bool) -> bool {
    *b
}

/// Which labels the text task asks participants to retype.
///
/// - `thesis`: as the thesis ran it (sec. 3.3 and 5): each shape scene's label, and both
///   labels of each depth scene, one text trial per label, on the very stimulus the
///   participant answered the shape or depth question on. Comparable with the thesis, but
///   the word has been seen before (in four gauge trials, or one depth trial), so the
///   task measures memory as well as legibility.
/// - `fresh` (the default): each text trial shows a label of its own — a separate
///   placement on the same geometry (model and view), with a word that appears nowhere
///   else in the session, verified as its method demands (readable, or hidden in
///   `opaque`). It measures legibility alone; it is not the thesis's protocol.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TextTask {
    Thesis,
    Fresh,
}

impl TextTask {
    pub fn as_str(self) -> &'static str {
        match self {
            TextTask::Thesis => "thesis",
            TextTask::Fresh => "fresh",
        }
    }
}

/// The rules that make a trial fair. Lengths in pixels are at the package's image size;
/// depths are in fitted units (the model's bounding sphere has radius 1).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Fairness {
    /// Least distance of a gauge point or label anchor from the outline, an occluding
    /// contour or the image border.
    pub silhouette_margin_px: f64,
    /// Largest slant of the surface at a gauge point.
    pub max_slant_deg: f64,
    /// Least distance between gauge points.
    pub gauge_spacing_px: f64,
    /// Clearance around a label's box where no gauge point may lie.
    pub label_clearance_px: f64,
    /// Height of a label's text line on screen.
    pub label_height_px: f64,
    /// Least legible height on screen (checked on every label as placed).
    pub min_label_px: f64,
    /// Least difference between the two labels' distances to the visible surface.
    pub depth_margin: f64,
    /// Labels lie at most this far in front of the visible surface ...
    pub max_in_front: f64,
    /// ... and at most this far behind it (and never behind the model's back).
    pub max_behind: f64,
    /// Least distance of a label from the visible surface along the line of sight, so
    /// that label and surface never coincide (they would merge into one sample).
    pub min_label_offset: f64,
    /// Least horizontal gap between the two labels' boxes, so left and right are
    /// unambiguous.
    pub left_right_gap_px: f64,
    /// Placement attempts per scene before it is reported as unfair.
    pub attempts: u32,
}

impl Default for Fairness {
    fn default() -> Self {
        Fairness {
            silhouette_margin_px: 12.0,
            max_slant_deg: 80.0,
            gauge_spacing_px: 40.0,
            label_clearance_px: 16.0,
            label_height_px: 22.0,
            min_label_px: 14.0,
            depth_margin: 0.1,
            max_in_front: 0.6,
            max_behind: 0.6,
            min_label_offset: 0.02,
            left_right_gap_px: 16.0,
            attempts: 400,
        }
    }
}

fn default_slug() -> String {
    "study".into()
}
fn default_title() -> String {
    "Transparency perception study".into()
}
fn one() -> u32 {
    1
}
fn four() -> u32 {
    4
}
fn default_size() -> [u32; 2] {
    [512, 512]
}
fn default_pitch() -> f64 {
    15.0
}
fn default_zoom() -> f64 {
    1.0
}
fn default_methods() -> Vec<StudyMethod> {
    StudyMethod::presets()
}

/// Upper bounds that keep a recipe from asking for hours of ray casting.
pub const MAX_MODELS: usize = 64;
pub const MAX_VIEWS: u32 = 36;
pub const MAX_GAUGES: u32 = 64;
pub const MAX_LABEL_PAIRS: u32 = 64;
pub const MAX_SIDE: u32 = 2048;
pub const MAX_ATTENTION_CHECKS: u32 = 8;

fn is_zero(n: &u32) -> bool {
    *n == 0
}

impl Recipe {
    /// The text task's mode: as written, else `fresh`.
    pub fn text_task(&self) -> TextTask {
        self.text_task.unwrap_or(TextTask::Fresh)
    }

    pub fn from_json(text: &str) -> Result<Recipe> {
        let r: Recipe = crate::package::parse_checked(text).map_err(|e| GenerateError::Recipe(e.to_string()))?;
        r.validate()?;
        Ok(r)
    }

    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(GenerateError::Recipe(m));
        check_slug(&self.slug).map_err(|e| GenerateError::Recipe(e.to_string()))?;
        crate::package::check_title(&self.title).map_err(|e| GenerateError::Recipe(format!("title: {e}")))?;
        if self.models.is_empty() || self.models.len() > MAX_MODELS {
            return bad(format!("models: give 1..={MAX_MODELS} OBJ files"));
        }
        let mut stems = std::collections::BTreeSet::new();
        for m in &self.models {
            if !stems.insert(model_name(m)) {
                return bad(format!(
                    "models: two models are named {:?} (file stems must differ)",
                    model_name(m)
                ));
            }
        }
        if let Some(p) = &self.practice_model
            && !self.models.contains(p)
            && stems.contains(&model_name(p))
        {
            return bad(format!(
                "practice_model {p:?} has the same name ({:?}) as a test model but is another file",
                model_name(p)
            ));
        }
        if self.views == 0 || self.views > MAX_VIEWS {
            return bad(format!("views must be in 1..={MAX_VIEWS}, got {}", self.views));
        }
        if self.gauges > MAX_GAUGES {
            return bad(format!("gauges must be at most {MAX_GAUGES}, got {}", self.gauges));
        }
        if self.label_pairs > MAX_LABEL_PAIRS {
            return bad(format!(
                "label_pairs must be at most {MAX_LABEL_PAIRS}, got {}",
                self.label_pairs
            ));
        }
        if self.attention_checks > MAX_ATTENTION_CHECKS {
            return bad(format!(
                "attention_checks must be at most {MAX_ATTENTION_CHECKS} per part, got {}",
                self.attention_checks
            ));
        }
        if self.gauges == 0 && self.label_pairs == 0 {
            return bad("gauges and label_pairs are both 0: nothing to generate".into());
        }
        let [w, h] = self.size;
        if !(64..=MAX_SIDE).contains(&w) || !(64..=MAX_SIDE).contains(&h) {
            return bad(format!("size: each side must be in 64..={MAX_SIDE}, got [{w}, {h}]"));
        }
        crate::package::check_methods(&self.methods).map_err(GenerateError::Recipe)?;
        if !self.pitch_deg.is_finite() || self.pitch_deg.abs() > 89.0 {
            return bad(format!("pitch_deg must be within ±89, got {}", self.pitch_deg));
        }
        if !(self.zoom >= 0.25 && self.zoom <= 4.0) {
            return bad(format!("zoom must be in [0.25, 4], got {}", self.zoom));
        }
        let f = &self.fairness;
        let positive = [
            ("silhouette_margin_px", f.silhouette_margin_px),
            ("gauge_spacing_px", f.gauge_spacing_px),
            ("label_height_px", f.label_height_px),
            ("min_label_px", f.min_label_px),
            ("depth_margin", f.depth_margin),
            ("max_behind", f.max_behind),
            ("min_label_offset", f.min_label_offset),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return bad(format!("fairness.{name} must be a positive number, got {v}"));
            }
        }
        for (name, v) in [
            ("label_clearance_px", f.label_clearance_px),
            ("max_in_front", f.max_in_front),
            ("left_right_gap_px", f.left_right_gap_px),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(format!("fairness.{name} must be a number ≥ 0, got {v}"));
            }
        }
        if !(f.max_slant_deg > 0.0 && f.max_slant_deg < 90.0) {
            return bad(format!(
                "fairness.max_slant_deg must be in (0, 90), got {}",
                f.max_slant_deg
            ));
        }
        if f.label_height_px < f.min_label_px {
            return bad(format!(
                "fairness.label_height_px ({}) is below min_label_px ({}): no label would be legible",
                f.label_height_px, f.min_label_px
            ));
        }
        if f.attempts == 0 || f.attempts > 100_000 {
            return bad(format!("fairness.attempts must be in 1..=100000, got {}", f.attempts));
        }
        if f.min_label_offset >= f.max_behind {
            return bad("fairness.min_label_offset must be below max_behind".into());
        }
        if f.max_in_front + f.max_behind < f.depth_margin {
            return bad(
                "fairness: max_in_front + max_behind is smaller than depth_margin, so no pair can differ by it".into(),
            );
        }
        Ok(())
    }
}

/// A model's name in the package: its file stem.
/// How a recipe names a model uploaded to the server (`upload:bunny-scan`), which no
/// file in the model root can be confused with.
pub const UPLOAD_PREFIX: &str = "upload:";

/// A model's name in the package: an uploaded model's given name, or the file's stem.
pub fn model_name(file: &str) -> String {
    if let Some(name) = file.strip_prefix(UPLOAD_PREFIX) {
        return name.to_string();
    }
    std::path::Path::new(file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| file.to_string())
}
