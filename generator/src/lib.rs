//! Diaphane's test-setup generator (the thesis's "Generator", sec. 3.2, computed rather
//! than clicked): for a model and a view it finds fair gauge points with their exact
//! normals, places label pairs whose answer (which label is closer to the visible
//! surface) follows from geometry, and writes it all as a study package.
//!
//! Every answer comes from the exact CPU reference ([`diaphane_renderer::Reference`]),
//! never from an image. Every scene is checked after it is made ([`verify_scene`]);
//! a scene that cannot be made fair is reported ([`GenerateError::Unfair`]), never
//! emitted silently. The same recipe and seed give byte-identical packages.

pub mod error;
pub mod package;
pub mod recipe;
pub mod rng;
pub mod surface;
pub mod visibility;
pub mod words;

use std::collections::BTreeMap;
use std::sync::Arc;

use diaphane_renderer::StudyMethod;
use diaphane_renderer::geometry::Model;
use diaphane_renderer::labels::PlacedLabel;
use diaphane_renderer::spec::{CameraSpec, LabelSpec, Projection, Rgb};
use diaphane_renderer::{ModelGeometry, ModelRoot, Reference, RenderError, Scene, SceneSpec};
use glam::DVec3;

pub use diaphane_i18n::Language;
pub use error::{GenerateError, Result};
pub use package::{
    BadTitle, GaugeTruth, LabelTruth, MAX_METHODS, MAX_SCENES, MAX_TEXT_TRIALS, MAX_TITLE_CHARS, ModelInfo,
    PackageScene, Pixel, Rejection, Side, StudyPackage, Task, TextTrial, Truth, View, check_title, nul_at,
};
pub use recipe::{Fairness, Recipe, TextTask, UPLOAD_PREFIX, model_name};
use rng::Stream;
pub use surface::{FirstSurface, SurfaceMap};
use visibility::{Demand, Look, Looks};

/// Labels keep this many pixels inside the image on every side.
pub const IMAGE_INSET_PX: f64 = 2.0;

/// Why a candidate gauge point is unfair.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum GaugeProblem {
    OutsideImage,
    NotOnModel,
    NearSilhouette,
    FacesAway,
    TooSlanted,
    UnderLabel,
}

impl GaugeProblem {
    pub fn describe(self) -> &'static str {
        match self {
            GaugeProblem::OutsideImage => "outside the image",
            GaugeProblem::NotOnModel => "not on the model",
            GaugeProblem::NearSilhouette => "too close to a silhouette, occluding contour or the image border",
            GaugeProblem::FacesAway => "the surface faces away from the viewer",
            GaugeProblem::TooSlanted => "the surface's slant exceeds the limit",
            GaugeProblem::UnderLabel => "under or next to a label",
        }
    }
}

/// Slant (eq. 2.13) and tilt (eq. 2.12) of a unit view-space normal, in degrees.
/// The cosine is clamped so that a normal a rounding error longer than 1 gives 0°,
/// not NaN; tilt of the view-facing normal (x = y = 0) is atan2(0, 0) = 0.
pub fn slant_tilt_deg(n: [f64; 3]) -> (f64, f64) {
    (n[2].clamp(-1.0, 1.0).acos().to_degrees(), n[1].atan2(n[0]).to_degrees())
}

/// Checks one gauge point against the fairness rules and returns its exact truth.
/// `labels` are the screen boxes of the scene's labels.
pub fn check_gauge(
    map: &SurfaceMap,
    x: i64,
    y: i64,
    labels: &[[f64; 4]],
    fairness: &Fairness,
) -> std::result::Result<GaugeTruth, GaugeProblem> {
    if x < 0 || y < 0 || x as usize >= map.width || y as usize >= map.height {
        return Err(GaugeProblem::OutsideImage);
    }
    let (ux, uy) = (x as usize, y as usize);
    let first = map.at(ux, uy).ok_or(GaugeProblem::NotOnModel)?;
    let edge_distance = map.distance_at(ux, uy);
    if edge_distance < fairness.silhouette_margin_px {
        return Err(GaugeProblem::NearSilhouette);
    }
    let n = first.normal;
    if !(n.z > 0.0) {
        return Err(GaugeProblem::FacesAway);
    }
    let (slant, tilt) = slant_tilt_deg(n.into());
    if slant > fairness.max_slant_deg {
        return Err(GaugeProblem::TooSlanted);
    }
    let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
    let c = fairness.label_clearance_px;
    if labels
        .iter()
        .any(|b| cx >= b[0] - c && cx <= b[2] + c && cy >= b[1] - c && cy <= b[3] + c)
    {
        return Err(GaugeProblem::UnderLabel);
    }
    Ok(GaugeTruth {
        x: ux as u32,
        y: uy as u32,
        normal: n.into(),
        slant_deg: slant,
        tilt_deg: tilt,
        depth: first.depth,
        edge_distance_px: edge_distance,
    })
}

/// Whether a pixel is fair for a gauge or a label's centre: on the model, facing the
/// viewer, slant within the limit (behind a grazing surface the distance along the line
/// of sight says little about the distance to the surface), away from every edge.
pub fn is_fair_anchor(map: &SurfaceMap, i: usize, fairness: &Fairness) -> bool {
    map.first[i].is_some_and(|f| f.normal.z > 0.0 && slant_tilt_deg(f.normal.into()).0 <= fairness.max_slant_deg)
        && map.edge_distance[i] >= fairness.silhouette_margin_px
}

/// Tallies the reasons of failed attempts, for the report of an unfair scene.
/// For a failed full check, the last attempt's detail is kept too: which label, in
/// which method, looked how (what a researcher needs to see why a method of their own
/// cannot meet its demand).
#[derive(Default)]
struct Reasons(BTreeMap<String, u32>, BTreeMap<String, String>);

impl Reasons {
    fn add(&mut self, why: impl Into<String>) {
        *self.0.entry(why.into()).or_default() += 1;
    }
    fn add_problem(&mut self, p: Problem) {
        if p.detail != p.kind {
            self.1.insert(p.kind.clone(), p.detail);
        }
        self.add(p.kind);
    }
    fn summary(&self, attempts: u32, checked: u32) -> String {
        let mut v: Vec<(&String, &u32)> = self.0.iter().collect();
        v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        let parts: Vec<String> = v
            .iter()
            .map(|(w, n)| match self.1.get(*w) {
                Some(detail) if w.starts_with("in ") => format!("{n}× {w}, the last: {detail}"),
                _ => format!("{n}× {w}"),
            })
            .collect();
        format!(
            "no fair placement in {attempts} attempts, {checked} of them checked in full with their stimuli ({})",
            parts.join("; ")
        )
    }
}

/// Most candidate placements of one scene that get the full check, the one that renders
/// how their labels look in every method. Each costs a few label-sized windows of the
/// exact renderer per method (the model's BVH is built once per view); the geometric
/// filters before it are cheap and bounded by `fairness.attempts`.
pub const MAX_CHECKED_CANDIDATES: u32 = 48;

/// Anchors per label of a depth scene whose relief ([`ViewContext::relief`]) is measured
/// to find where a label can be the farther one of its pair.
const RELIEF_SAMPLES: usize = 2048;

/// A depth label is placed at a depth among those of the visible surface under its box,
/// at a quantile drawn from this range: it lies in front of the surface over roughly
/// that share of its box, which is what the opaque method will show of it (the rendered
/// check then measures the share exactly against [`visibility::CROSSING_MIN_SEEN`] and
/// [`visibility::CROSSING_MAX_SEEN`]).
pub const CROSSING_QUANTILES: (f64, f64) = (0.15, 0.85);

/// A text label is placed behind the deepest point of the visible surface under its box
/// by this many times `min_label_offset` (drawn), and in front of the second surface
/// everywhere: clear of the first surface (the two never merge into one sample, and the
/// opaque method hides the whole word), and seen through one layer only when the object
/// is transparent.
pub const TEXT_LABEL_BEHIND: (f64, f64) = (1.5, 3.0);

/// Why a scene fails its check: `kind` is what the tally of an unfair scene counts, and
/// `detail` says which label, gauge or method and by how much.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub kind: String,
    pub detail: String,
}

impl Problem {
    fn plain(why: impl Into<String>) -> Problem {
        let why = why.into();
        Problem {
            kind: why.clone(),
            detail: why,
        }
    }
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.detail)
    }
}

impl std::error::Error for Problem {}

/// One model seen from one view, ready for placing labels and gauges.
struct ViewContext {
    model: Arc<Model>,
    spec: SceneSpec,
    scene: Scene,
    map: SurfaceMap,
    /// The view's model geometry, shared by every candidate's rendered check.
    geometry: ModelGeometry,
    /// Pixels (index) where an anchor is fair: on the model, away from every edge.
    safe: Vec<usize>,
    /// Summed-area table of pixels on the model ((w + 1) × (h + 1)), so that whether a
    /// label's box lies wholly over the model costs four lookups.
    on_model: Vec<u32>,
}

impl ViewContext {
    fn new(model: Arc<Model>, spec: SceneSpec, fairness: &Fairness) -> Result<ViewContext> {
        let scene = Scene::with_model(spec.clone(), model.clone())?;
        let (map, geometry) = SurfaceMap::with_geometry(&scene);
        let safe = (0..map.width * map.height)
            .filter(|&i| is_fair_anchor(&map, i, fairness))
            .collect();
        let (w, h) = (map.width, map.height);
        let mut on_model = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            for x in 0..w {
                let here = u32::from(map.first[y * w + x].is_some());
                on_model[(y + 1) * (w + 1) + x + 1] =
                    here + on_model[y * (w + 1) + x + 1] + on_model[(y + 1) * (w + 1) + x] - on_model[y * (w + 1) + x];
            }
        }
        Ok(ViewContext {
            model,
            spec,
            scene,
            map,
            geometry,
            safe,
            on_model,
        })
    }

    /// The pixel range `[x0, x1) × [y0, y1)` whose centres lie in the box of extent
    /// `(w, h)` centred on pixel `anchor`, clipped to the image.
    fn box_range(&self, anchor: usize, (w, h): (f64, f64)) -> (usize, usize, usize, usize) {
        let width = self.map.width;
        let (cx, cy) = ((anchor % width) as f64 + 0.5, (anchor / width) as f64 + 0.5);
        // Pixel x's centre x + 0.5 lies in [c − w/2, c + w/2].
        let first = |c: f64, half: f64| (c - half - 0.5).ceil().max(0.0) as usize;
        let last = |c: f64, half: f64, n: usize| ((c + half - 0.5).floor() + 1.0).clamp(0.0, n as f64) as usize;
        (
            first(cx, w / 2.0),
            first(cy, h / 2.0),
            last(cx, w / 2.0, width),
            last(cy, h / 2.0, self.map.height),
        )
    }

    /// Whether every pixel under a label's box is on the model.
    fn box_on_model(&self, anchor: usize, extent: (f64, f64)) -> bool {
        let (x0, y0, x1, y1) = self.box_range(anchor, extent);
        if x1 <= x0 || y1 <= y0 {
            return false;
        }
        let w1 = self.map.width + 1;
        let t = &self.on_model;
        let inside = t[y1 * w1 + x1] + t[y0 * w1 + x0] - t[y0 * w1 + x1] - t[y1 * w1 + x0];
        inside as usize == (x1 - x0) * (y1 - y0)
    }

    /// Why no scene of this view can be fair, if none can.
    fn unusable(&self, id: &str, least_safe: usize) -> Option<Rejection> {
        let reason = if self.map.touches_border() {
            "the model is cut off by the image border in this view (lower the recipe's zoom)".to_string()
        } else if self.safe.len() < least_safe {
            "the model has too few pixels far enough from its silhouette in this view".to_string()
        } else {
            return None;
        };
        Some(Rejection {
            scene: id.into(),
            reason,
        })
    }

    /// A label of `text` centred on pixel `i`, `offset` behind the visible surface
    /// there (negative: in front), `height_px` tall on screen.
    fn label_at(&self, text: &str, i: usize, offset: f64, height_px: f64) -> (LabelSpec, f64, f64) {
        let w = self.map.width;
        let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let surface = self.map.first[i].expect("anchors are on the model").depth;
        let depth = surface + offset;
        let cam = &self.scene.camera;
        let to_model = cam.model_view().inverse();
        let position = to_model.transform_point3(cam.view_position(x, y, depth));
        let height = to_model
            .transform_vector3(DVec3::Y * height_px * self.map.pixel_size)
            .length();
        (
            LabelSpec {
                text: text.to_string(),
                position: position.into(),
                height,
                normal: None,
                up: None,
                colour: Rgb([0.0, 0.0, 0.0]),
                opacity: 1.0,
            },
            depth,
            surface,
        )
    }

    fn with_labels(&self, labels: Vec<LabelSpec>) -> Result<(SceneSpec, Scene)> {
        let mut spec = self.spec.clone();
        spec.labels = labels;
        let scene = Scene::with_model(spec.clone(), self.model.clone())?;
        Ok((spec, scene))
    }

    /// Width and height on screen of a label of `text` (orthographic and facing the
    /// camera, its box does not depend on where it is placed), measured on the first
    /// safe pixel.
    fn label_extent(&self, text: &str, height_px: f64) -> Result<(f64, f64)> {
        let (l, _, _) = self.label_at(text, self.safe[0], 0.0, height_px);
        let (_, scene) = self.with_labels(vec![l])?;
        let b = scene.labels[0].bbox.unwrap_or([0.0; 4]);
        Ok((b[2] - b[0], b[3] - b[1]))
    }

    /// Safe pixels on which a label of this extent lies wholly inside the image and
    /// wholly over the model (so that the opaque method can hide it, or cut it).
    fn anchors_for(&self, extent: (f64, f64)) -> Vec<usize> {
        let (w, h) = extent;
        let (iw, ih) = (self.map.width as f64, self.map.height as f64);
        let m = IMAGE_INSET_PX + 1.0;
        self.safe
            .iter()
            .copied()
            .filter(|&i| {
                let (x, y) = ((i % self.map.width) as f64 + 0.5, (i / self.map.width) as f64 + 0.5);
                x - w / 2.0 >= m && x + w / 2.0 <= iw - m && y - h / 2.0 >= m && y + h / 2.0 <= ih - m
            })
            .filter(|&i| self.box_on_model(i, extent))
            .collect()
    }

    /// The first surface under every pixel centre of a label's box (extent `(w, h)`,
    /// centred on pixel `anchor`), or None where part of the box is off the model.
    fn surface_under(&self, anchor: usize, extent: (f64, f64)) -> Option<Vec<FirstSurface>> {
        let (x0, y0, x1, y1) = self.box_range(anchor, extent);
        let mut under = Vec::with_capacity((x1 - x0) * (y1 - y0));
        for y in y0..y1 {
            for x in x0..x1 {
                under.push(*self.map.at(x, y)?);
            }
        }
        (!under.is_empty()).then_some(under)
    }

    /// How far from its surface (at its centre) a label of this extent, centred on
    /// `anchor` and crossing the surface ([`CROSSING_QUANTILES`]), can lie at most
    /// within the recipe's range; 0 where its box is not wholly over the model.
    fn relief(&self, anchor: usize, extent: (f64, f64), fairness: &Fairness) -> f64 {
        let Some(under) = self.surface_under(anchor, extent) else {
            return 0.0;
        };
        let mut depths: Vec<f64> = under.iter().map(|f| f.depth).collect();
        depths.sort_by(f64::total_cmp);
        let s = self.surface(anchor).depth;
        let lo = (quantile(&depths, CROSSING_QUANTILES.0) - s).max(-fairness.max_in_front);
        let hi = (quantile(&depths, CROSSING_QUANTILES.1) - s).min(fairness.max_behind);
        lo.abs().max(hi.abs())
    }

    fn surface(&self, i: usize) -> FirstSurface {
        self.map.first[i].expect("anchors are on the model")
    }
}

/// Offsets from the surface at each label's centre (behind: positive), one from each
/// of `ranges` (those that keep the label crossing its surface), that are at least
/// `min_label_offset` from 0 (label and surface never merge into one sample) and whose
/// absolute values differ by at least `depth_margin`; None where no such pair exists.
/// The label that can be farther from its surface is made the farther one, then both
/// offsets are drawn within what that leaves.
fn crossing_offsets(ranges: [(f64, f64); 2], fairness: &Fairness, rng: &mut Stream) -> Option<[f64; 2]> {
    let m = fairness.min_label_offset;
    // The largest and the smallest allowed |offset| of a range.
    let farthest = |(lo, hi): (f64, f64)| lo.abs().max(hi.abs());
    let nearest = |(lo, hi): (f64, f64)| if lo <= m && hi >= -m { m } else { lo.abs().min(hi.abs()) };
    if ranges.iter().any(|&(lo, hi)| !(lo <= hi) || farthest((lo, hi)) < m) {
        return None;
    }
    let far = if farthest(ranges[0]) >= farthest(ranges[1]) {
        0
    } else {
        1
    };
    let near = 1 - far;
    if farthest(ranges[far]) < nearest(ranges[near]) + fairness.depth_margin {
        return None;
    }
    for _ in 0..64 {
        let o = ranges.map(|(lo, hi)| rng.range(lo, hi));
        if o.iter().all(|v| v.abs() >= m) && o[far].abs() - o[near].abs() >= fairness.depth_margin {
            return Some(o);
        }
    }
    None
}

/// The deepest a label can lie over these pixels while no pixel sees it through more
/// than one layer: wherever it is behind the first surface it must be `margin` in front
/// of the second. A pixel limits the depth to its second surface (less the margin), or to
/// its first where the two are closer than the margin.
fn one_layer_limit(under: &[FirstSurface], margin: f64) -> f64 {
    under
        .iter()
        .map(|f| f.depth.max(f.second_depth - margin))
        .fold(f64::INFINITY, f64::min)
}

/// The value at quantile `q` in [0, 1] of sorted `v` (nearest rank).
fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = (q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i]
}

/// Screen box checks shared by every label: inside the image, legible.
fn label_problem(placed: &PlacedLabel, size: [u32; 2], fairness: &Fairness) -> Option<&'static str> {
    let Some(b) = placed.bbox else {
        return Some("a label has no screen box");
    };
    let (w, h) = (size[0] as f64, size[1] as f64);
    if b[0] < IMAGE_INSET_PX || b[1] < IMAGE_INSET_PX || b[2] > w - IMAGE_INSET_PX || b[3] > h - IMAGE_INSET_PX {
        return Some("a label reaches out of the image");
    }
    if !(placed.screen_height_px >= fairness.min_label_px) {
        return Some("a label is too small to read");
    }
    None
}

fn label_truth(
    placed: &PlacedLabel,
    anchor: usize,
    width: usize,
    depth: f64,
    surface: f64,
    side: Option<Side>,
) -> LabelTruth {
    LabelTruth {
        text: placed.text.clone(),
        side,
        anchor: Pixel {
            x: (anchor % width) as u32,
            y: (anchor / width) as u32,
        },
        bbox: placed.bbox.expect("checked by label_problem"),
        screen_height_px: placed.screen_height_px,
        depth,
        surface_depth: surface,
        surface_distance: (depth - surface).abs(),
        looks: BTreeMap::new(),
    }
}

/// Which scene is being made: its id (which also keys its random stream), its model's
/// name in the package, its view, the recipe's seed and its methods.
struct SceneId<'a> {
    id: &'a str,
    model_name: &'a str,
    view: &'a View,
    seed: u64,
    methods: &'a [StudyMethod],
    /// The study's language: the attention checks' instructions are in it.
    language: Language,
}

fn base_scene(at: &SceneId<'_>, task: Task, spec: SceneSpec) -> PackageScene {
    PackageScene {
        id: at.id.to_string(),
        task,
        practice: false,
        model_name: at.model_name.to_string(),
        view: at.view.clone(),
        spec,
        methods: BTreeMap::new(),
        normal_map: None,
        gauge_position: Vec::new(),
        left_text: None,
        right_text: None,
        closer: None,
        truth: Truth::default(),
        attention_check: false,
        instruction: None,
        after_trials: None,
    }
}

/// The last step of every placement: the candidate scene passes the very check that
/// `study import` runs ([`check_scene`]: its geometry, and its labels as each method's
/// stimulus shows them), and keeps what the stimuli showed; or the attempt fails with
/// the check's reason.
fn accept(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
    mut s: PackageScene,
) -> std::result::Result<PackageScene, Problem> {
    let looks = check_scene(&s, &view.model, at.methods, fairness, &view.map, &view.geometry)?;
    for t in &mut s.truth.labels {
        t.looks = looks.get(&t.text).cloned().unwrap_or_default();
    }
    Ok(s)
}

/// A shape scene: one label (whose text the participant retypes) just behind the
/// visible surface, and `gauges` fair gauge points spread by Poisson-disk dart throwing.
fn shape_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    gauges: u32,
    word: &str,
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let id = at.id;
    let mut rng = Stream::new(at.seed, id);
    let mut reasons = Reasons::default();
    if let Some(r) = view.unusable(id, 1) {
        return Err(r);
    }
    let extent = match view.label_extent(word, fairness.label_height_px) {
        Ok(extent) => extent,
        Err(e) => {
            return Err(Rejection {
                scene: id.into(),
                reason: format!("the label cannot be laid out: {e}"),
            });
        }
    };
    let anchors = view.anchors_for(extent);
    if anchors.is_empty() {
        return Err(Rejection {
            scene: id.into(),
            reason: format!("no fair pixel leaves room for the label {word:?} inside the image and over the model"),
        });
    }
    let (mut attempts, mut checked) = (0, 0);
    while attempts < fairness.attempts && checked < MAX_CHECKED_CANDIDATES {
        attempts += 1;
        let anchor = anchors[rng.index(anchors.len())];
        // Just behind the visible surface over the label's whole box: hidden by the opaque
        // method, readable through a transparent object (thesis fig. 5.1, sec. 5.2).
        let Some(under) = view.surface_under(anchor, extent) else {
            reasons.add("the label's box is not wholly over the model");
            continue;
        };
        // Behind the first surface everywhere; in front of the second where the surface
        // allows it (then a transparent object shows it through one layer), else as close
        // behind the first as the offset rules allow (the rendered check decides).
        let m = fairness.min_label_offset;
        let deepest = under.iter().map(|f| f.depth).fold(f64::NEG_INFINITY, f64::max);
        let back = under.iter().map(|f| f.back_depth).fold(f64::INFINITY, f64::min);
        let (lo, mut hi) = (deepest + m * TEXT_LABEL_BEHIND.0, deepest + m * TEXT_LABEL_BEHIND.1);
        let one_layer = one_layer_limit(&under, m);
        if one_layer > lo {
            hi = hi.min(one_layer);
        }
        if !(hi < back) {
            reasons.add("the model is too thin there to hide a label behind its surface");
            continue;
        }
        let depth = rng.range(lo, hi);
        let offset = depth - view.surface(anchor).depth;
        if offset > fairness.max_behind {
            reasons.add("the surface under the label is too uneven to hide it just behind");
            continue;
        }
        let (label, depth, surface) = view.label_at(word, anchor, offset, fairness.label_height_px);
        let Ok((spec, scene)) = view.with_labels(vec![label]) else {
            reasons.add("the label could not be laid out");
            continue;
        };
        let placed = &scene.labels[0];
        if let Some(p) = label_problem(placed, spec.size, fairness) {
            reasons.add(p);
            continue;
        }
        let boxes = [placed.bbox.expect("checked")];
        // Every fair pixel in a random order; accept those far enough from all taken.
        let mut order = view.safe.clone();
        rng.shuffle(&mut order);
        let mut taken: Vec<GaugeTruth> = Vec::new();
        let spacing2 = fairness.gauge_spacing_px * fairness.gauge_spacing_px;
        for i in order {
            if taken.len() == gauges as usize {
                break;
            }
            let (x, y) = ((i % view.map.width) as i64, (i / view.map.width) as i64);
            let far = taken.iter().all(|t| {
                let (dx, dy) = (t.x as f64 - x as f64, t.y as f64 - y as f64);
                dx * dx + dy * dy >= spacing2
            });
            if far && let Ok(t) = check_gauge(&view.map, x, y, &boxes, fairness) {
                taken.push(t);
            }
        }
        if taken.len() < gauges as usize {
            reasons.add(format!("only {} of {gauges} gauge points fit", taken.len()));
            continue;
        }
        // Reading order (top to bottom, then left to right) makes packages easy to read;
        // the study shows them in its own order.
        taken.sort_by_key(|t| (t.y, t.x));
        let mut s = base_scene(at, Task::Shape, spec);
        s.gauge_position = taken.iter().map(|t| Pixel { x: t.x, y: t.y }).collect();
        s.truth = Truth {
            gauges: taken,
            labels: vec![label_truth(placed, anchor, view.map.width, depth, surface, None)],
        };
        checked += 1;
        match accept(view, at, fairness, s) {
            Ok(s) => return Ok(s),
            Err(p) => {
                tracing::debug!("{id}: candidate {checked} refused: {}", p.detail);
                reasons.add_problem(p)
            }
        }
    }
    Err(Rejection {
        scene: id.into(),
        reason: reasons.summary(attempts, checked),
    })
}

/// A depth scene: two labels side by side over the model, each crossing its visible
/// surface, whose distances to that surface (at their centres) differ by at least the
/// margin.
fn depth_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    words: [&str; 2],
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let id = at.id;
    let mut rng = Stream::new(at.seed, id);
    let mut reasons = Reasons::default();
    if let Some(r) = view.unusable(id, 2) {
        return Err(r);
    }
    let w = view.map.width;
    let mut extents = [(0.0, 0.0); 2];
    for k in 0..2 {
        extents[k] = view
            .label_extent(words[k], fairness.label_height_px)
            .map_err(|e| Rejection {
                scene: id.into(),
                reason: format!("the label {:?} cannot be laid out: {e}", words[k]),
            })?;
    }
    let candidates = extents.map(|e| view.anchors_for(e));
    if candidates.iter().any(|c| c.is_empty()) {
        return Err(Rejection {
            scene: id.into(),
            reason: "no fair pixel leaves room for both labels inside the image and over the model".into(),
        });
    }
    // Centres this far apart horizontally leave the gap between the two boxes.
    let apart = (extents[0].0 + extents[1].0) / 2.0 + fairness.left_right_gap_px + 1.0;
    // Anchors where a label crossing its surface can still lie far enough from it to be
    // the farther label of the pair: on a smooth stretch of surface every crossing label
    // is close to it. A sample of at most RELIEF_SAMPLES anchors per label is measured.
    let far_enough = fairness.depth_margin + fairness.min_label_offset;
    let deep = [0, 1].map(|k| {
        let step = candidates[k].len().div_ceil(RELIEF_SAMPLES).max(1);
        candidates[k]
            .iter()
            .step_by(step)
            .copied()
            .filter(|&i| view.relief(i, extents[k], fairness) >= far_enough)
            .collect::<Vec<usize>>()
    });
    let (mut attempts, mut checked) = (0, 0);
    while attempts < fairness.attempts && checked < MAX_CHECKED_CANDIDATES {
        attempts += 1;
        // One of the two (either, by a coin) is drawn where the surface has relief.
        let first_far = rng.unit() < 0.5;
        let pool = |k: usize, far: bool| {
            if far && !deep[k].is_empty() {
                &deep[k]
            } else {
                &candidates[k]
            }
        };
        let firsts = pool(0, first_far);
        let a = firsts[rng.index(firsts.len())];
        let (xa, ya) = ((a % w) as f64, (a / w) as f64);
        // Side by side: clearly apart horizontally, and no more apart vertically than
        // horizontally, so that "left" and "right" describe them.
        let partners: Vec<usize> = pool(1, !first_far)
            .iter()
            .copied()
            .filter(|&b| {
                let (dx, dy) = (((b % w) as f64 - xa).abs(), ((b / w) as f64 - ya).abs());
                dx >= apart && dx >= dy
            })
            .collect();
        if partners.is_empty() {
            reasons.add("no room for the second label beside the first");
            continue;
        }
        let anchors = [a, partners[rng.index(partners.len())]];
        let (Some(u0), Some(u1)) = (
            view.surface_under(anchors[0], extents[0]),
            view.surface_under(anchors[1], extents[1]),
        ) else {
            reasons.add("a label's box is not wholly over the model");
            continue;
        };
        // Each label at a depth among those of the surface under its box, so that it
        // crosses the surface: the opaque method hides part of it and shows the rest,
        // the visibility discontinuity that method relies on (thesis sec. 5.2).
        let unders = [u0, u1];
        let sorted = unders.each_ref().map(|u| {
            let mut d: Vec<f64> = u.iter().map(|f| f.depth).collect();
            d.sort_by(f64::total_cmp);
            d
        });
        let offsets = crossing_offsets(
            [0, 1].map(|k| {
                let s = view.surface(anchors[k]).depth;
                let lo = quantile(&sorted[k], CROSSING_QUANTILES.0) - s;
                let hi = quantile(&sorted[k], CROSSING_QUANTILES.1) - s;
                // Within the recipe's range; and where the surface allows it, where it is
                // behind the first surface, in front of the second one (seen through one
                // layer of a transparent object).
                let (lo, hi) = (lo.max(-fairness.max_in_front), hi.min(fairness.max_behind));
                let one_layer = one_layer_limit(&unders[k], fairness.min_label_offset) - s;
                (lo, if one_layer > lo { hi.min(one_layer) } else { hi })
            }),
            fairness,
            &mut rng,
        );
        let Some(offsets) = offsets else {
            reasons.add("the surface under the labels is too even for distances that differ by the margin");
            continue;
        };
        let mut labels = Vec::new();
        let mut depths = Vec::new();
        for k in 0..2 {
            let (l, d, s) = view.label_at(words[k], anchors[k], offsets[k], fairness.label_height_px);
            labels.push(l);
            depths.push((d, s));
        }
        let Ok((spec, scene)) = view.with_labels(labels) else {
            reasons.add("the labels could not be laid out");
            continue;
        };
        if let Some(p) = scene.labels.iter().find_map(|l| label_problem(l, spec.size, fairness)) {
            reasons.add(p);
            continue;
        }
        let b = [0, 1].map(|k| scene.labels[k].bbox.expect("checked"));
        let (left, right) = if b[0][0] + b[0][2] <= b[1][0] + b[1][2] {
            (0, 1)
        } else {
            (1, 0)
        };
        if b[left][2] + fairness.left_right_gap_px > b[right][0] {
            reasons.add("the labels are not clearly left and right of each other");
            continue;
        }
        let sides = |k: usize| if k == left { Side::Left } else { Side::Right };
        let truths: Vec<LabelTruth> = [left, right]
            .into_iter()
            .map(|k| {
                label_truth(
                    &scene.labels[k],
                    anchors[k],
                    w,
                    depths[k].0,
                    depths[k].1,
                    Some(sides(k)),
                )
            })
            .collect();
        let closer = if truths[0].surface_distance < truths[1].surface_distance {
            Side::Left
        } else {
            Side::Right
        };
        let mut s = base_scene(at, Task::Depth, spec);
        s.left_text = Some(truths[0].text.clone());
        s.right_text = Some(truths[1].text.clone());
        s.closer = Some(closer);
        s.truth.labels = truths;
        checked += 1;
        match accept(view, at, fairness, s) {
            Ok(s) => return Ok(s),
            Err(p) => {
                tracing::debug!("{id}: candidate {checked} refused: {}", p.detail);
                reasons.add_problem(p)
            }
        }
    }
    Err(Rejection {
        scene: id.into(),
        reason: reasons.summary(attempts, checked),
    })
}

/// Attention checks: the shape check's instruction, written on its stimulus, in the
/// study's language (`attention-shape` in `locales/*/server.ftl`).
pub fn shape_check_instruction(language: Language) -> String {
    diaphane_i18n::message(language, "attention-shape", &[])
}

/// The depth check's instruction, naming the label to choose (`attention-depth`).
pub fn depth_check_instruction(language: Language, word: &str) -> String {
    diaphane_i18n::message(language, "attention-depth", &[("word", diaphane_i18n::Arg::Text(word))])
}

/// A depth check's other label floats this far (fitted units) in front of the nearest
/// surface under its box, and at least [`ATTENTION_MIN_CLEARANCE`]: clearly in front,
/// readable in every method.
pub const ATTENTION_LABEL_IN_FRONT: f64 = 0.3;
pub const ATTENTION_MIN_CLEARANCE: f64 = 0.15;
/// Placements tried for one attention check.
const ATTENTION_ATTEMPTS: u32 = 8;
/// An attention check's gauge and labels lie above this share of the image's height:
/// the page writes the instruction across the bottom.
pub const ATTENTION_NOTE_TOP: f64 = 0.75;
/// Gauge pixels tried for one shape check.
const ATTENTION_GAUGE_CANDIDATES: usize = 64;

/// A shape attention check: one fair gauge point on the view's model, no label, and the
/// instruction to point the gauge at the viewer — the answer, `[0, 0, 1]`, whatever the
/// surface there. An instructed response, so that passing it does not depend on the
/// method under test (a check that were harder in one method would exclude more of that
/// method's participants and bias the comparison between methods).
fn attention_shape_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let mut rng = Stream::new(at.seed, at.id);
    let mut reasons = Reasons::default();
    let w = view.map.width;
    // Above the bottom quarter, where the page writes the instruction.
    let mut order: Vec<usize> = view
        .safe
        .iter()
        .copied()
        .filter(|&i| (i / w) as f64 <= ATTENTION_NOTE_TOP * view.map.height as f64)
        .collect();
    rng.shuffle(&mut order);
    let mut checked = 0;
    for i in order.into_iter().take(ATTENTION_GAUGE_CANDIDATES) {
        let Ok(mut t) = check_gauge(&view.map, (i % w) as i64, (i / w) as i64, &[], fairness) else {
            reasons.add("the gauge point is unfair");
            continue;
        };
        t.normal = [0.0, 0.0, 1.0];
        (t.slant_deg, t.tilt_deg) = slant_tilt_deg(t.normal);
        let mut s = base_scene(at, Task::Shape, view.spec.clone());
        s.gauge_position = vec![Pixel { x: t.x, y: t.y }];
        s.truth.gauges = vec![t];
        s.attention_check = true;
        s.instruction = Some(shape_check_instruction(at.language));
        checked += 1;
        match accept(view, at, fairness, s) {
            Ok(s) => return Ok(s),
            Err(p) => reasons.add_problem(p),
        }
    }
    Err(Rejection {
        scene: at.id.into(),
        reason: reasons.summary(ATTENTION_GAUGE_CANDIDATES as u32, checked),
    })
}

/// A depth attention check: a depth scene placed as any other, whose farther label is
/// then moved clearly in front of the surface (readable in every method), with the
/// instruction to choose the closer one by name. The answer follows from the geometry
/// as in every depth scene, and the instruction gives it away on purpose.
fn attention_depth_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    words: [&str; 2],
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let mut last = String::new();
    for attempt in 0..ATTENTION_ATTEMPTS {
        // Each attempt its own random stream; the scene keeps the check's id.
        let id = format!("{}#{attempt}", at.id);
        let tried = SceneId {
            id: &id,
            model_name: at.model_name,
            view: at.view,
            seed: at.seed,
            methods: at.methods,
            language: at.language,
        };
        match depth_scene(view, &tried, words, fairness) {
            Ok(s) => match label_in_front(view, at, fairness, s) {
                Ok(s) => return Ok(s),
                Err(why) => last = why,
            },
            Err(r) => last = r.reason,
        }
    }
    Err(Rejection {
        scene: at.id.into(),
        reason: format!("no attention check could be placed in {ATTENTION_ATTEMPTS} attempts; the last: {last}"),
    })
}

/// The depth scene `s` with its farther label moved clearly in front of the surface,
/// made an attention check (see [`attention_depth_scene`]), and checked.
fn label_in_front(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
    mut s: PackageScene,
) -> std::result::Result<PackageScene, String> {
    let closer = s.closer.ok_or("a depth scene without an answer")?;
    let (near, far) = {
        let find = |side| s.truth.labels.iter().find(|t| t.side == Some(side)).cloned();
        let other = if closer == Side::Left { Side::Right } else { Side::Left };
        (
            find(closer).ok_or("no closer label")?,
            find(other).ok_or("no farther label")?,
        )
    };
    let w = view.map.width;
    let anchor = far.anchor.y as usize * w + far.anchor.x as usize;
    let extent = view
        .label_extent(&far.text, fairness.label_height_px)
        .map_err(|e| e.to_string())?;
    let under = view
        .surface_under(anchor, extent)
        .ok_or("the label's box is not over the model")?;
    let nearest = under.iter().map(|f| f.depth).fold(f64::INFINITY, f64::min);
    let at_anchor = view.surface(anchor).depth;
    // In front of the nearest surface under it, and farther from the surface than the
    // closer label by twice the margin; never in front of the bounding sphere (the near
    // clip plane sits just outside it).
    let (distance, _) = view.spec.camera.distance_and_half_extent();
    let depth = (nearest - ATTENTION_LABEL_IN_FRONT)
        .min(at_anchor - near.surface_distance - 2.0 * fairness.depth_margin)
        .max(distance - 1.0 + fairness.min_label_offset);
    if nearest - depth < ATTENTION_MIN_CLEARANCE {
        return Err("the surface is too close to the front of the view to float a label before it".into());
    }
    let (moved, depth, surface) = view.label_at(&far.text, anchor, depth - at_anchor, fairness.label_height_px);
    let labels = s
        .spec
        .labels
        .iter()
        .map(|l| if l.text == far.text { moved.clone() } else { l.clone() })
        .collect();
    let (spec, scene) = view.with_labels(labels).map_err(|e| e.to_string())?;
    let placed = scene
        .labels
        .iter()
        .find(|l| l.text == far.text)
        .ok_or("the moved label is gone")?;
    if let Some(p) = label_problem(placed, spec.size, fairness) {
        return Err(p.into());
    }
    let note = ATTENTION_NOTE_TOP * f64::from(spec.size[1]);
    if scene.labels.iter().any(|l| l.bbox.is_none_or(|b| b[3] > note)) {
        return Err("a label lies where the page writes the instruction".into());
    }
    let moved_truth = label_truth(placed, anchor, w, depth, surface, far.side);
    for t in &mut s.truth.labels {
        if t.text == far.text {
            *t = moved_truth.clone();
        }
    }
    s.spec = spec;
    s.id = at.id.to_string();
    s.attention_check = true;
    s.instruction = Some(depth_check_instruction(at.language, &near.text));
    accept(view, at, fairness, s).map_err(|p| p.detail)
}

/// Where a part's `k` attention checks go among its `n` test trials: distinct numbers
/// of test trials each follows, in 1..=n (never first in the part), ascending; at most
/// `n` of them. Seeded by the recipe's seed and the part.
pub fn attention_places(seed: u64, task: Task, n: usize, k: u32) -> Vec<u32> {
    let mut rng = Stream::new(
        seed,
        if task == Task::Shape {
            "attention-shape"
        } else {
            "attention-depth"
        },
    );
    let mut after: Vec<u32> = (1..=n as u32).collect();
    rng.shuffle(&mut after);
    after.truncate((k as usize).min(n));
    after.sort_unstable();
    after
}

/// What a label of scene `s` must look like in method `m`: the thesis's demand by task,
/// except a depth check's label in front, which must be readable everywhere.
fn demand_for(s: &PackageScene, label: &str, m: &StudyMethod) -> Demand {
    let labels = s.spec.labels.len();
    match s.task {
        Task::Shape | Task::Text => Demand::text_label(m, labels),
        Task::Depth if is_attention_front(s, label) => Demand::Readable,
        Task::Depth => Demand::depth_label(m, labels),
    }
}

/// Whether `label` is a depth attention check's label in front: the one its
/// instruction names, which must be readable in every method.
fn is_attention_front(s: &PackageScene, label: &str) -> bool {
    let closer_text = match s.closer {
        Some(Side::Left) => s.left_text.as_deref(),
        Some(Side::Right) => s.right_text.as_deref(),
        None => None,
    };
    s.attention_check && s.task == Task::Depth && closer_text != Some(label)
}

/// The method-less scene spec of a view.
pub fn view_spec(model: &str, size: [u32; 2], zoom: f64, v: &View) -> SceneSpec {
    SceneSpec {
        model: model.to_string(),
        size,
        camera: CameraSpec {
            projection: Projection::Orthographic,
            yaw_deg: v.yaw_deg,
            pitch_deg: v.pitch_deg,
            zoom,
            ..CameraSpec::default()
        },
        ..SceneSpec::from_json(&serde_json::json!({ "model": model }).to_string()).expect("a minimal spec is valid")
    }
}

/// The test views of a recipe: evenly spaced yaw starting 30° off the model's front
/// (an axis-aligned front view often shows a model at its flattest).
pub fn test_views(recipe: &Recipe) -> Vec<View> {
    (0..recipe.views)
        .map(|k| View {
            yaw_deg: 30.0 + 360.0 * k as f64 / recipe.views as f64,
            pitch_deg: recipe.pitch_deg,
        })
        .collect()
}

/// The practice view: halfway between the first two test views (or opposite the only
/// one), from a little higher, so it is never a test view.
pub fn practice_view(recipe: &Recipe) -> View {
    View {
        yaw_deg: 30.0 + 180.0 / recipe.views as f64,
        pitch_deg: (recipe.pitch_deg + 15.0).clamp(-89.0, 89.0),
    }
}

/// Generates the study package of a recipe.
pub fn generate(recipe: &Recipe, models: &ModelRoot) -> Result<StudyPackage> {
    generate_with_uploads(recipe, models, &BTreeMap::new())
}

/// [`generate`], where the recipe may name uploaded models as `upload:<name>`:
/// `uploads` maps each such reference to its file under the model root (the server's
/// `models/uploads/<blake3>.obj`). The package names the model `<name>` and records
/// the file and its hash; its recipe keeps the reference as written.
pub fn generate_with_uploads(
    recipe: &Recipe,
    models: &ModelRoot,
    uploads: &BTreeMap<String, String>,
) -> Result<StudyPackage> {
    recipe.validate()?;
    let file_of = |reference: &str| -> Result<String> {
        match reference.strip_prefix(recipe::UPLOAD_PREFIX) {
            Some(_) => uploads
                .get(reference)
                .cloned()
                .ok_or_else(|| GenerateError::Recipe(format!("models: no uploaded model {reference:?}"))),
            None => Ok(reference.to_string()),
        }
    };
    let f = &recipe.fairness;
    let mut deck = words::Deck::of(recipe.seed, recipe.language);
    let mut scenes = Vec::new();
    let mut rejected = Vec::new();
    let mut infos = Vec::new();
    let mut text_trials = Vec::new();
    let methods = &recipe.methods;
    let text_task = recipe.text_task();
    // `fresh`: the views whose shape scene was made, for a label of the text task's own
    // once every other scene has drawn its words (so those scenes are the same in both
    // modes, and the text task's words are new to the session). Only the model and view
    // are kept: a view's surface map is rebuilt then rather than held for the whole run.
    let mut text_views: Vec<TextView> = Vec::new();
    // Every scene passed the full check (`check_scene`) as its last placement step, so
    // a made scene is kept and an unplaceable one reported.
    let mut push = |r: std::result::Result<PackageScene, Rejection>, scenes: &mut Vec<PackageScene>| match r {
        Ok(s) => scenes.push(s),
        Err(r) => rejected.push(r),
    };
    let mut loaded: BTreeMap<String, Arc<Model>> = BTreeMap::new();
    let mut load = |file: &str| -> Result<Arc<Model>> {
        if let Some(m) = loaded.get(file) {
            return Ok(m.clone());
        }
        let m = models.load(file)?;
        loaded.insert(file.to_string(), m.clone());
        Ok(m)
    };
    for reference in &recipe.models {
        let file = &file_of(reference)?;
        let model = load(file)?;
        let name = model_name(reference);
        infos.push(ModelInfo {
            name: name.clone(),
            file: file.clone(),
            blake3: model.content_hash.clone(),
            triangles: model.triangle_count(),
        });
        for (k, v) in test_views(recipe).iter().enumerate() {
            let start = std::time::Instant::now();
            let view = Arc::new(ViewContext::new(
                model.clone(),
                view_spec(file, recipe.size, recipe.zoom, v),
                f,
            )?);
            tracing::info!(
                "{name} view {}: surface map in {:.0} ms ({} fair pixels)",
                k + 1,
                start.elapsed().as_secs_f64() * 1e3,
                view.safe.len()
            );
            let start = std::time::Instant::now();
            if recipe.gauges > 0 {
                let id = format!("{name}-v{}-shape", k + 1);
                let word = deck.draw();
                let at = SceneId {
                    id: &id,
                    model_name: &name,
                    view: v,
                    seed: recipe.seed,
                    methods,
                    language: recipe.language,
                };
                let r = shape_scene(&view, &at, recipe.gauges, &word, f);
                if let Ok(s) = &r {
                    match text_task {
                        TextTask::Thesis => text_trials.push(TextTrial {
                            id: format!("{id}-text"),
                            scene: id.clone(),
                            text: s.truth.labels[0].text.clone(),
                            side: None,
                            practice: false,
                        }),
                        TextTask::Fresh => text_views.push(TextView {
                            prefix: format!("{name}-v{}", k + 1),
                            model_name: name.clone(),
                            view: v.clone(),
                            practice: false,
                            model: model.clone(),
                            file: file.clone(),
                        }),
                    }
                }
                push(r, &mut scenes);
            }
            for j in 0..recipe.label_pairs {
                let id = format!("{name}-v{}-depth-{}", k + 1, j + 1);
                let pair = deck.draw_pair();
                let at = SceneId {
                    id: &id,
                    model_name: &name,
                    view: v,
                    seed: recipe.seed,
                    methods,
                    language: recipe.language,
                };
                let r = depth_scene(&view, &at, [&pair[0], &pair[1]], f);
                if text_task == TextTask::Thesis
                    && let Ok(s) = &r
                {
                    // Both labels, one trial each (the thesis's two input fields, timed and
                    // scored apart).
                    for l in &s.truth.labels {
                        let side = l.side.expect("a depth label has its side");
                        text_trials.push(TextTrial {
                            id: format!("{id}-text-{}", if side == Side::Left { "left" } else { "right" }),
                            scene: id.clone(),
                            text: l.text.clone(),
                            side: Some(side),
                            practice: false,
                        });
                    }
                }
                push(r, &mut scenes);
            }
            tracing::info!(
                "{name} view {}: scenes placed in {:.0} ms",
                k + 1,
                start.elapsed().as_secs_f64() * 1e3
            );
        }
    }
    // Practice: one scene per task from a view (or model) the test never shows.
    let practice_reference = recipe
        .practice_model
        .clone()
        .unwrap_or_else(|| recipe.models[0].clone());
    let practice_file = file_of(&practice_reference)?;
    let practice_model = load(&practice_file)?;
    let practice_name = model_name(&practice_reference);
    if !infos.iter().any(|m| m.name == practice_name) {
        infos.push(ModelInfo {
            name: practice_name.clone(),
            file: practice_file.clone(),
            blake3: practice_model.content_hash.clone(),
            triangles: practice_model.triangle_count(),
        });
    }
    let pv = practice_view(recipe);
    let view = ViewContext::new(
        practice_model.clone(),
        view_spec(&practice_file, recipe.size, recipe.zoom, &pv),
        f,
    )?;
    let practice = |r: std::result::Result<PackageScene, Rejection>| {
        r.map(|mut s| {
            s.practice = true;
            s
        })
    };
    if recipe.gauges > 0 {
        let word = deck.draw();
        let at = SceneId {
            id: "practice-shape",
            model_name: &practice_name,
            view: &pv,
            seed: recipe.seed,
            methods,
            language: recipe.language,
        };
        let r = practice(shape_scene(&view, &at, recipe.gauges.min(2), &word, f));
        if let Ok(s) = &r {
            match text_task {
                // The text task's practice: the practice shape scene's label.
                TextTask::Thesis => text_trials.push(TextTrial {
                    id: "practice-shape-text".into(),
                    scene: s.id.clone(),
                    text: s.truth.labels[0].text.clone(),
                    side: None,
                    practice: true,
                }),
                TextTask::Fresh => text_views.insert(
                    0,
                    TextView {
                        prefix: "practice".into(),
                        model_name: practice_name.clone(),
                        view: pv.clone(),
                        practice: true,
                        model: practice_model.clone(),
                        file: practice_file.clone(),
                    },
                ),
            }
        }
        push(r, &mut scenes);
    }
    if recipe.label_pairs > 0 {
        let pair = deck.draw_pair();
        let at = SceneId {
            id: "practice-depth",
            model_name: &practice_name,
            view: &pv,
            seed: recipe.seed,
            methods,
            language: recipe.language,
        };
        push(practice(depth_scene(&view, &at, [&pair[0], &pair[1]], f)), &mut scenes);
    }
    if recipe.attention_checks > 0 {
        // Each part's checks at distinct random places after 1..=n of its n test
        // trials (seeded): never first, and outside the models the Latin square orders.
        for task in [Task::Shape, Task::Depth] {
            let n = package::test_trials_of(&scenes, task);
            for (j, k) in attention_places(recipe.seed, task, n, recipe.attention_checks)
                .into_iter()
                .enumerate()
            {
                let name = if task == Task::Shape { "shape" } else { "depth" };
                let id = format!("attention-{name}-{}", j + 1);
                let at = SceneId {
                    id: &id,
                    model_name: &practice_name,
                    view: &pv,
                    seed: recipe.seed,
                    methods,
                    language: recipe.language,
                };
                let r = match task {
                    Task::Depth => {
                        let pair = deck.draw_pair();
                        attention_depth_scene(&view, &at, [&pair[0], &pair[1]], f)
                    }
                    _ => attention_shape_scene(&view, &at, f),
                };
                push(
                    r.map(|mut s| {
                        s.after_trials = Some(k);
                        s
                    }),
                    &mut scenes,
                );
            }
        }
    }
    // `fresh`: each text trial's label of its own, on its shape scene's geometry, drawn
    // last so that every word in it is new to the session.
    let mut seen: std::collections::BTreeSet<String> = scenes
        .iter()
        .flat_map(|s| s.spec.labels.iter().map(|l| l.text.clone()))
        .collect();
    for t in &text_views {
        let (prefix, model_name, is_practice) = (&t.prefix, &t.model_name, &t.practice);
        let id = format!("{prefix}-text");
        let word = words::draw_unseen(&mut deck, &seen).ok_or_else(|| {
            GenerateError::Recipe(format!(
                "text_task \"fresh\": the word list has {} words and the recipe's other scenes use {} of them, \
                 so the text task has no word left that is not seen elsewhere: use fewer models, views or label \
                 pairs, or text_task \"thesis\"",
                words::list(recipe.language).len(),
                seen.len()
            ))
        })?;
        seen.insert(word.clone());
        let view = ViewContext::new(
            t.model.clone(),
            view_spec(&t.file, recipe.size, recipe.zoom, &t.view),
            f,
        )?;
        let at = SceneId {
            id: &id,
            model_name,
            view: &t.view,
            seed: recipe.seed,
            methods,
            language: recipe.language,
        };
        let r = shape_scene(&view, &at, 0, &word, f).map(|mut s| {
            s.task = Task::Text;
            s.practice = *is_practice;
            s.gauge_position.clear();
            s
        });
        if let Ok(s) = &r {
            text_trials.push(TextTrial {
                id: if *is_practice {
                    "practice-text".into()
                } else {
                    id.clone()
                },
                scene: id.clone(),
                text: s.truth.labels[0].text.clone(),
                side: None,
                practice: *is_practice,
            });
        }
        push(r, &mut scenes);
    }
    if !rejected.is_empty() && !recipe.skip_unfair {
        return Err(GenerateError::Unfair(rejected));
    }
    let mut recipe = recipe.clone();
    recipe.text_task = Some(text_task);
    let recipe = &recipe;
    let package = StudyPackage {
        format: package::FORMAT.into(),
        slug: recipe.slug.clone(),
        title: recipe.title.clone(),
        generator: package::GeneratorInfo {
            diaphane: diaphane_renderer::VERSION.into(),
            recipe: recipe.clone(),
        },
        models: infos,
        methods: recipe.methods.clone(),
        scenes,
        text_trials,
        skipped: rejected,
    };
    if package.trials_outside_practice() == 0 && !package.skipped.is_empty() {
        // Every scene was skipped as unfair: a package without trials is no study, and
        // the reasons are the useful answer.
        return Err(GenerateError::Unfair(package.skipped));
    }
    package.check()?;
    Ok(package)
}

/// A view whose `fresh` text scene is placed once every other scene has its words.
struct TextView {
    /// The scene ids' stem: `{model}-v{k}`, or `practice`.
    prefix: String,
    model_name: String,
    view: View,
    practice: bool,
    model: Arc<Model>,
    file: String,
}

/// The order in which a scene's methods are rendered for its check: the most demanding
/// first (opaque: hidden or crossing labels), so that a failing candidate fails early.
fn check_order(m: &StudyMethod, labels: usize) -> u8 {
    use diaphane_renderer::spec::Method;
    match m.preset() {
        Some(Method::Opaque) => 0,
        Some(Method::Classic) => 1,
        Some(Method::Ghosting) => 2,
        Some(Method::LabelsOver) => 4,
        None if m.is_opaque(labels) => 0,
        None => 3,
    }
}

/// Checks a scene as participants will see it, against the geometry and its rendered
/// stimuli, not against its own stored numbers:
/// - it resolves in every method with the same geometry (camera, label placement);
/// - the model is not cut off by the image border (`map` is of the scene's view);
/// - its labels are legible and inside the image;
/// - every gauge point passes [`check_gauge`] again on `map` with the stored normal,
///   and no label lies in front of it;
/// - every label's distance to the visible surface is recomputed from its position; a
///   depth scene's `closer`, margin, left/right order and side-by-side placement follow;
/// - in every method's stimulus (the exact reference renderer, the model geometry of
///   `geometry`), each label looks as the thesis says it must ([`visibility::Demand`]).
///
/// Returns how each label (by text) looked in each method (by name). The generator runs
/// it as the last step of every placement, `study import` on every scene it stores
/// ([`verify_scene`]).
pub fn check_scene(
    s: &PackageScene,
    model: &Arc<Model>,
    methods: &[StudyMethod],
    fairness: &Fairness,
    map: &SurfaceMap,
    geometry: &ModelGeometry,
) -> std::result::Result<BTreeMap<String, Looks>, Problem> {
    let meshes = model.meshes.len() as u32;
    // A method changes how samples are shaded and composited, never where they are:
    // every method must resolve to the same camera and label placement, so one exact
    // reference answers for all of them.
    let mut scenes = Vec::with_capacity(methods.len());
    for m in methods {
        let spec = m.applied(&s.spec);
        scenes.push((
            m,
            Scene::with_model(spec, model.clone()).map_err(|e| Problem::plain(e.to_string()))?,
        ));
    }
    let Some((_, first)) = scenes.first() else {
        return Err(Problem::plain("no methods to check"));
    };
    for (m, scene) in &scenes {
        let same_view = scene.camera.model_view() == first.camera.model_view()
            && scene.camera.projection_matrix == first.camera.projection_matrix;
        let same_labels = scene.labels.len() == first.labels.len()
            && scene
                .labels
                .iter()
                .zip(&first.labels)
                .all(|(a, b)| a.corners == b.corners && a.bbox == b.bbox && a.text == b.text);
        if !(same_view && same_labels) {
            return Err(Problem::plain(format!(
                "{} places the geometry differently from the other methods",
                m.name()
            )));
        }
    }
    if (map.width, map.height) != (first.width() as usize, first.height() as usize) {
        return Err(Problem::plain("the surface map is not of this scene's view"));
    }
    if map.touches_border() {
        return Err(Problem::plain(
            "the model is cut off by the image border in this view (lower the recipe's zoom)",
        ));
    }
    for l in &first.labels {
        if let Some(p) = label_problem(l, s.spec.size, fairness) {
            return Err(Problem {
                kind: p.into(),
                detail: format!("label {:?}: {p}", l.text),
            });
        }
    }
    let boxes: Vec<[f64; 4]> = first.labels.iter().filter_map(|l| l.bbox).collect();
    let reference = Reference::with_model_geometry(first, geometry).map_err(|e| Problem::plain(e.to_string()))?;
    for g in &s.truth.gauges {
        let fresh = check_gauge(map, g.x as i64, g.y as i64, &boxes, fairness).map_err(|p| Problem {
            kind: format!("a gauge is unfair: {}", p.describe()),
            detail: format!("gauge ({}, {}) is unfair: {}", g.x, g.y, p.describe()),
        })?;
        if s.attention_check {
            // The check's answer is the instruction's, not the surface's.
            if g.normal != [0.0, 0.0, 1.0] {
                return Err(Problem::plain(format!(
                    "gauge ({}, {}): a shape attention check's answer is [0, 0, 1]",
                    g.x, g.y
                )));
            }
        } else if (DVec3::from(fresh.normal) - DVec3::from(g.normal)).length() > 1e-9 {
            return Err(Problem::plain(format!(
                "gauge ({}, {}): the stored normal is not the surface's",
                g.x, g.y
            )));
        }
        let samples = reference.samples(g.x as f64 + 0.5, g.y as f64 + 0.5);
        if samples.first().is_none_or(|f| f.mesh >= meshes) {
            return Err(Problem::plain(format!(
                "gauge ({}, {}) is covered by a label or hits nothing",
                g.x, g.y
            )));
        }
    }
    // Each label's distance to the visible surface, from its position.
    let mv = first.camera.model_view();
    let mut distances = Vec::new();
    for t in &s.truth.labels {
        let Some(spec) = s.spec.labels.iter().find(|l| l.text == t.text) else {
            return Err(Problem::plain(format!(
                "the truth names a label {:?} the scene does not have",
                t.text
            )));
        };
        let centre = mv.transform_point3(DVec3::from(spec.position));
        let Some([px, py, depth]) = first.camera.project_view(centre) else {
            return Err(Problem::plain(format!("label {:?} is behind the camera", t.text)));
        };
        let (ax, ay) = (t.anchor.x as usize, t.anchor.y as usize);
        if (px - (ax as f64 + 0.5)).abs() > 1e-6 || (py - (ay as f64 + 0.5)).abs() > 1e-6 {
            return Err(Problem::plain(format!(
                "label {:?} is not centred on its anchor pixel",
                t.text
            )));
        }
        if ax >= map.width || ay >= map.height || !is_fair_anchor(map, ay * map.width + ax, fairness) {
            return Err(Problem {
                kind: "a label is centred where the surface is ambiguous".into(),
                detail: format!("label {:?} is centred where the surface is ambiguous", t.text),
            });
        }
        let surface = map.at(ax, ay).expect("a fair anchor is on the model").depth;
        let distance = (depth - surface).abs();
        if distance < fairness.min_label_offset {
            return Err(Problem {
                kind: "a label lies on the surface".into(),
                detail: format!("label {:?} lies on the surface", t.text),
            });
        }
        if (distance - t.surface_distance).abs() > 1e-9 {
            return Err(Problem::plain(format!(
                "label {:?} is {distance} from the surface, the truth says {}",
                t.text, t.surface_distance
            )));
        }
        // A depth check's label in front (the one that must be readable everywhere).
        let in_front = is_attention_front(s, &t.text);
        if in_front && !(depth <= surface - ATTENTION_MIN_CLEARANCE) {
            return Err(Problem::plain(format!(
                "label {:?} of a depth attention check is not clearly in front of the surface",
                t.text
            )));
        }
        distances.push((t.side, t.text.as_str(), distance));
    }
    if s.task == Task::Depth {
        let side = |sd: Side| distances.iter().find(|d| d.0 == Some(sd)).copied();
        let (Some(left), Some(right)) = (side(Side::Left), side(Side::Right)) else {
            return Err(Problem::plain("a depth scene needs a left and a right label"));
        };
        if Some(left.1) != s.left_text.as_deref() || Some(right.1) != s.right_text.as_deref() {
            return Err(Problem::plain(
                "leftText/rightText are not the labels on the left and the right",
            ));
        }
        if (left.2 - right.2).abs() < fairness.depth_margin {
            return Err(Problem::plain(
                "the labels' distances to the surface differ by less than the margin",
            ));
        }
        let closer = if left.2 < right.2 { Side::Left } else { Side::Right };
        if s.closer != Some(closer) {
            return Err(Problem::plain(format!(
                "closer is {:?}, but by geometry it is {closer:?}",
                s.closer
            )));
        }
        let bbox = |text: &str| first.labels.iter().find(|l| l.text == text).and_then(|l| l.bbox);
        let (Some(l), Some(r)) = (bbox(left.1), bbox(right.1)) else {
            return Err(Problem::plain("the depth scene's labels have no screen box"));
        };
        if !(l[2] + fairness.left_right_gap_px <= r[0]) {
            return Err(Problem {
                kind: "the labels are not clearly left and right of each other".into(),
                detail: format!("left label ends at x = {:.1}, right begins at {:.1}", l[2], r[0]),
            });
        }
        let (dx, dy) = (
            (r[0] + r[2] - l[0] - l[2]) / 2.0,
            ((r[1] + r[3] - l[1] - l[3]) / 2.0).abs(),
        );
        if !(dx >= dy) {
            return Err(Problem {
                kind: "the labels are stacked rather than side by side".into(),
                detail: format!("the labels' centres are {dx:.1} px apart horizontally but {dy:.1} px vertically"),
            });
        }
    }
    // How each label looks in each method's stimulus.
    let mut order: Vec<&(&StudyMethod, Scene)> = scenes.iter().collect();
    order.sort_by_key(|(m, _)| check_order(m, s.spec.labels.len()));
    let mut looks: BTreeMap<String, Looks> = BTreeMap::new();
    for (m, scene) in order {
        let reference = Reference::with_model_geometry(scene, geometry).map_err(|e| Problem::plain(e.to_string()))?;
        let measured = visibility::measure(&reference, scene).map_err(|e| Problem::plain(e.to_string()))?;
        for (label, look) in scene.labels.iter().zip(measured) {
            let demand = demand_for(s, &label.text, m);
            demand.check(&look).map_err(|why| Problem {
                kind: format!("in {}, a label is not {}", m.name(), demand.name()),
                detail: format!("label {:?} in {}: {why}", label.text, m.name()),
            })?;
            looks
                .entry(label.text.clone())
                .or_default()
                .insert(m.name().to_string(), look);
        }
    }
    Ok(looks)
}

/// Why a package's scene is not true for the models on disk, or not as its stimuli show.
#[derive(Debug, thiserror::Error)]
pub enum Unverified {
    #[error(transparent)]
    Package(GenerateError),
    #[error("{0}")]
    Check(Problem),
    #[error("label {label:?}: the package records how it looks in {method}, which the study does not use")]
    UnusedMethod { label: String, method: String },
    #[error(
        "label {label:?} in {method}: the package says {:.3} of it is seen at contrast {:.3}, its stimulus shows {:.3} at {:.3}",
        stored.seen, stored.contrast, shown.seen, shown.contrast
    )]
    LookDiffers {
        label: String,
        method: String,
        stored: Look,
        shown: Look,
    },
    #[error("scene {scene}: unknown model {model:?}")]
    UnknownModel { scene: String, model: String },
    #[error("scene {scene}: its spec renders {spec:?}, not {file:?}")]
    OtherFile { scene: String, spec: String, file: String },
    #[error("model {model}: {source}")]
    Model { model: String, source: GenerateError },
    #[error(
        "{file} is not the file this package was made from (blake3 {found}, the package says {expected}); \
         regenerate the package for this model"
    )]
    ModelChanged {
        file: String,
        found: String,
        expected: String,
    },
    #[error("scene {scene}: {source}")]
    Render { scene: String, source: RenderError },
    #[error("scene {scene}: {source}")]
    Scene { scene: String, source: Box<Unverified> },
}

/// [`check_scene`], and the looks the package stores for each label must be the ones its
/// stimuli show (a package made by a generator that measured nothing stores none).
pub fn verify_scene(
    s: &PackageScene,
    model: &Arc<Model>,
    methods: &[StudyMethod],
    fairness: &Fairness,
    map: &SurfaceMap,
    geometry: &ModelGeometry,
) -> std::result::Result<(), Unverified> {
    let looks = check_scene(s, model, methods, fairness, map, geometry).map_err(Unverified::Check)?;
    for t in &s.truth.labels {
        if t.looks.is_empty() {
            continue;
        }
        let fresh = looks.get(&t.text).cloned().unwrap_or_default();
        for (method, stored) in &t.looks {
            let Some(shown) = fresh.get(method) else {
                return Err(Unverified::UnusedMethod {
                    label: t.text.clone(),
                    method: method.clone(),
                });
            };
            let same = (stored.seen - shown.seen).abs() <= 1e-12 && (stored.contrast - shown.contrast).abs() <= 1e-12;
            if !same {
                return Err(Unverified::LookDiffers {
                    label: t.text.clone(),
                    method: method.clone(),
                    stored: *stored,
                    shown: *shown,
                });
            }
        }
    }
    Ok(())
}

/// [`verify_scene`] for every scene of a package, with one first-surface map and model
/// geometry per view (model file and camera). `load` gives the model of a file, as on
/// disk now; the package's blake3 of each model must match it.
pub fn verify_package(
    package: &StudyPackage,
    load: impl Fn(&str) -> Result<Arc<Model>>,
) -> std::result::Result<(), Unverified> {
    package.check().map_err(Unverified::Package)?;
    let fairness = &package.generator.recipe.fairness;
    let mut maps: BTreeMap<String, (SurfaceMap, ModelGeometry)> = BTreeMap::new();
    for s in &package.scenes {
        let info = package
            .models
            .iter()
            .find(|m| m.name == s.model_name)
            .ok_or_else(|| Unverified::UnknownModel {
                scene: s.id.clone(),
                model: s.model_name.clone(),
            })?;
        if s.spec.model != info.file {
            return Err(Unverified::OtherFile {
                scene: s.id.clone(),
                spec: s.spec.model.clone(),
                file: info.file.clone(),
            });
        }
        let model = load(&info.file).map_err(|source| Unverified::Model {
            model: info.name.clone(),
            source,
        })?;
        if model.content_hash != info.blake3 {
            return Err(Unverified::ModelChanged {
                file: info.file.clone(),
                found: model.content_hash.clone(),
                expected: info.blake3.clone(),
            });
        }
        let mut plain = s.spec.clone();
        plain.labels.clear();
        let key = serde_json::to_string(&plain).expect("a spec serialises");
        if !maps.contains_key(&key) {
            let scene = Scene::with_model(plain, model.clone()).map_err(|source| Unverified::Render {
                scene: s.id.clone(),
                source,
            })?;
            maps.insert(key.clone(), SurfaceMap::with_geometry(&scene));
        }
        let (map, geometry) = &maps[&key];
        verify_scene(s, &model, &package.methods, fairness, map, geometry).map_err(|why| Unverified::Scene {
            scene: s.id.clone(),
            source: Box::new(why),
        })?;
    }
    Ok(())
}

/// One label of a package in one method's stimulus: how it looks, what the thesis
/// demands of it there, and whether it meets the demand.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LabelAudit {
    pub scene: String,
    pub task: Task,
    pub practice: bool,
    pub label: String,
    pub method: String,
    pub seen: f64,
    pub contrast: f64,
    pub demand: &'static str,
    /// Why the method demands it: the derivation from the method's definition.
    pub why: &'static str,
    /// None when the demand is met; why not otherwise.
    pub problem: Option<String>,
}

/// How every label of a package looks in every method's stimulus, measured as
/// [`check_scene`] measures it but without stopping at the first failure: what
/// `diaphane study audit` prints, for packages made by any version.
pub fn audit_package(package: &StudyPackage, load: impl Fn(&str) -> Result<Arc<Model>>) -> Result<Vec<LabelAudit>> {
    let mut out = Vec::new();
    let mut geometries: BTreeMap<String, ModelGeometry> = BTreeMap::new();
    for s in &package.scenes {
        let info = package
            .models
            .iter()
            .find(|m| m.name == s.model_name)
            .ok_or_else(|| GenerateError::Package(format!("scene {}: unknown model {:?}", s.id, s.model_name)))?;
        let model = load(&info.file)?;
        let mut plain = s.spec.clone();
        plain.labels.clear();
        let key = serde_json::to_string(&plain).expect("a spec serialises");
        if !geometries.contains_key(&key) {
            let scene = Scene::with_model(plain, model.clone())?;
            geometries.insert(key.clone(), Reference::new(&scene).model_geometry());
        }
        for m in &package.methods {
            let scene = Scene::with_model(m.applied(&s.spec), model.clone())?;
            let reference = Reference::with_model_geometry(&scene, &geometries[&key])?;
            let looks = visibility::measure(&reference, &scene)?;
            for (label, look) in scene.labels.iter().zip(looks) {
                let demand = demand_for(s, &label.text, m);
                let derived = visibility::Derived::of(m, s.spec.labels.len());
                out.push(LabelAudit {
                    scene: s.id.clone(),
                    task: s.task,
                    practice: s.practice,
                    label: label.text.clone(),
                    method: m.name().to_string(),
                    seen: look.seen,
                    contrast: look.contrast,
                    demand: demand.name(),
                    why: derived.why,
                    problem: demand.check(&look).err().map(|unmet| unmet.to_string()),
                });
            }
        }
    }
    Ok(out)
}
