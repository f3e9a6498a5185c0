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
pub mod words;

use std::collections::BTreeMap;
use std::sync::Arc;

use diaphane_renderer::geometry::Model;
use diaphane_renderer::labels::PlacedLabel;
use diaphane_renderer::spec::{CameraSpec, LabelSpec, Method, Projection, Rgb};
use diaphane_renderer::{ModelRoot, Reference, Scene, SceneSpec};
use glam::DVec3;

pub use error::{GenerateError, Result};
pub use package::{
    GaugeTruth, LabelTruth, ModelInfo, PackageScene, Pixel, Rejection, Side, StudyPackage, Task, TextTrial, Truth, View,
};
pub use recipe::{Fairness, Recipe, model_name};
use rng::Stream;
pub use surface::SurfaceMap;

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
#[derive(Default)]
struct Reasons(BTreeMap<String, u32>);

impl Reasons {
    fn add(&mut self, why: impl Into<String>) {
        *self.0.entry(why.into()).or_default() += 1;
    }
    fn summary(&self, attempts: u32) -> String {
        let mut v: Vec<(&String, &u32)> = self.0.iter().collect();
        v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        let parts: Vec<String> = v.iter().map(|(w, n)| format!("{n}× {w}")).collect();
        format!("no fair placement in {attempts} attempts ({})", parts.join("; "))
    }
}

/// One model seen from one view, ready for placing labels and gauges.
struct ViewContext {
    model: Arc<Model>,
    spec: SceneSpec,
    scene: Scene,
    map: SurfaceMap,
    /// Pixels (index) where an anchor is fair: on the model, away from every edge.
    safe: Vec<usize>,
}

impl ViewContext {
    fn new(model: Arc<Model>, spec: SceneSpec, fairness: &Fairness) -> Result<ViewContext> {
        let scene = Scene::with_model(spec.clone(), model.clone())?;
        let map = SurfaceMap::new(&scene);
        let safe = (0..map.width * map.height)
            .filter(|&i| is_fair_anchor(&map, i, fairness))
            .collect();
        Ok(ViewContext {
            model,
            spec,
            scene,
            map,
            safe,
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

    /// Safe pixels on which a label of this extent lies wholly inside the image.
    fn anchors_for(&self, (w, h): (f64, f64)) -> Vec<usize> {
        let (iw, ih) = (self.map.width as f64, self.map.height as f64);
        let m = IMAGE_INSET_PX + 1.0;
        self.safe
            .iter()
            .copied()
            .filter(|&i| {
                let (x, y) = ((i % self.map.width) as f64 + 0.5, (i / self.map.width) as f64 + 0.5);
                x - w / 2.0 >= m && x + w / 2.0 <= iw - m && y - h / 2.0 >= m && y + h / 2.0 <= ih - m
            })
            .collect()
    }

    fn thickness(&self, i: usize) -> f64 {
        let f = self.map.first[i].expect("anchors are on the model");
        (f.back_depth - f.depth).max(0.0)
    }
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
    }
}

/// Which scene is being made: its id (which also keys its random stream), its model's
/// name in the package, its view and the recipe's seed.
struct SceneId<'a> {
    id: &'a str,
    model_name: &'a str,
    view: &'a View,
    seed: u64,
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
    }
}

/// A shape scene: one label (whose text the participant retypes) behind the visible
/// surface, and `gauges` fair gauge points spread by Poisson-disk dart throwing.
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
    if view.safe.is_empty() {
        return Err(Rejection {
            scene: id.into(),
            reason: "the model has no pixel far enough from its silhouette in this view".into(),
        });
    }
    let anchors = match view.label_extent(word, fairness.label_height_px) {
        Ok(extent) => view.anchors_for(extent),
        Err(e) => {
            return Err(Rejection {
                scene: id.into(),
                reason: format!("the label cannot be laid out: {e}"),
            });
        }
    };
    if anchors.is_empty() {
        return Err(Rejection {
            scene: id.into(),
            reason: format!("no fair pixel leaves room for the label {word:?} inside the image"),
        });
    }
    for _ in 0..fairness.attempts {
        let anchor = anchors[rng.index(anchors.len())];
        // Behind the surface, inside the model: readable when the object is transparent,
        // hidden by the opaque method (thesis fig. 5.1).
        let behind = view.thickness(anchor).min(fairness.max_behind);
        if behind < 2.0 * fairness.min_label_offset {
            reasons.add("the model is too thin there to hide a label behind its surface");
            continue;
        }
        let offset = rng.range(0.25, 0.75) * behind;
        let offset = offset.max(fairness.min_label_offset);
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
        return Ok(s);
    }
    Err(Rejection {
        scene: id.into(),
        reason: reasons.summary(fairness.attempts),
    })
}

/// A depth scene: two labels over the model, one clearly left of the other, whose
/// distances to the visible surface differ by at least the margin.
fn depth_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    words: [&str; 2],
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let id = at.id;
    let mut rng = Stream::new(at.seed, id);
    let mut reasons = Reasons::default();
    if view.safe.len() < 2 {
        return Err(Rejection {
            scene: id.into(),
            reason: "the model has fewer than two pixels far enough from its silhouette in this view".into(),
        });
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
            reason: "no fair pixel leaves room for both labels inside the image".into(),
        });
    }
    // Centres this far apart horizontally leave the gap between the two boxes.
    let apart = (extents[0].0 + extents[1].0) / 2.0 + fairness.left_right_gap_px + 1.0;
    for _ in 0..fairness.attempts {
        let a = candidates[0][rng.index(candidates[0].len())];
        let xa = (a % w) as f64;
        let partners: Vec<usize> = candidates[1]
            .iter()
            .copied()
            .filter(|&b| ((b % w) as f64 - xa).abs() >= apart)
            .collect();
        if partners.is_empty() {
            reasons.add("no room for the second label clearly left or right of the first");
            continue;
        }
        let anchors = [a, partners[rng.index(partners.len())]];
        // Each label between max_in_front in front of the surface and max_behind behind
        // it, never behind the model's back; a few draws to find distances that differ.
        let ranges = anchors.map(|a| (-fairness.max_in_front, view.thickness(a).min(fairness.max_behind)));
        let mut offsets = None;
        for _ in 0..16 {
            let o = ranges.map(|(lo, hi)| rng.range(lo, hi));
            // Never on the surface itself, where label and surface would be one sample.
            let clear = o.iter().all(|v| v.abs() >= fairness.min_label_offset);
            if clear && (o[0].abs() - o[1].abs()).abs() >= fairness.depth_margin {
                offsets = Some(o);
                break;
            }
        }
        let Some(offsets) = offsets else {
            reasons.add("the model is too thin there for distances that differ by the margin");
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
        return Ok(s);
    }
    Err(Rejection {
        scene: id.into(),
        reason: reasons.summary(fairness.attempts),
    })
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
    recipe.validate()?;
    let f = &recipe.fairness;
    let mut deck = words::Deck::new(recipe.seed);
    let mut scenes = Vec::new();
    let mut rejected = Vec::new();
    let mut infos = Vec::new();
    let mut text_trials = Vec::new();
    let methods = &recipe.methods;
    // Every scene is verified against its view's map as soon as it is made.
    let mut push = |r: std::result::Result<PackageScene, Rejection>,
                    view: &ViewContext,
                    scenes: &mut Vec<PackageScene>|
     -> Result<()> {
        match r {
            Ok(s) => {
                verify_scene(&s, &view.model, methods, f, &view.map)
                    .map_err(|why| GenerateError::Package(format!("scene {} failed its own check: {why}", s.id)))?;
                scenes.push(s);
            }
            Err(r) => rejected.push(r),
        }
        Ok(())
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
    for file in &recipe.models {
        let model = load(file)?;
        let name = model_name(file);
        infos.push(ModelInfo {
            name: name.clone(),
            file: file.clone(),
            blake3: model.content_hash.clone(),
            triangles: model.triangle_count(),
        });
        for (k, v) in test_views(recipe).iter().enumerate() {
            let start = std::time::Instant::now();
            let view = ViewContext::new(model.clone(), view_spec(file, recipe.size, recipe.zoom, v), f)?;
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
                };
                let r = shape_scene(&view, &at, recipe.gauges, &word, f);
                if let Ok(s) = &r {
                    text_trials.push(TextTrial {
                        id: format!("{id}-text"),
                        scene: id.clone(),
                        text: s.truth.labels[0].text.clone(),
                        practice: false,
                    });
                }
                push(r, &view, &mut scenes)?;
            }
            for j in 0..recipe.label_pairs {
                let id = format!("{name}-v{}-depth-{}", k + 1, j + 1);
                let pair = deck.draw_pair();
                let at = SceneId {
                    id: &id,
                    model_name: &name,
                    view: v,
                    seed: recipe.seed,
                };
                push(depth_scene(&view, &at, [&pair[0], &pair[1]], f), &view, &mut scenes)?;
            }
            tracing::info!(
                "{name} view {}: scenes placed in {:.0} ms",
                k + 1,
                start.elapsed().as_secs_f64() * 1e3
            );
        }
    }
    // Practice: one scene per task from a view (or model) the test never shows.
    let practice_file = recipe
        .practice_model
        .clone()
        .unwrap_or_else(|| recipe.models[0].clone());
    let practice_model = load(&practice_file)?;
    let practice_name = model_name(&practice_file);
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
        practice_model,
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
        };
        let r = practice(shape_scene(&view, &at, recipe.gauges.min(2), &word, f));
        if let Ok(s) = &r {
            // The text task's practice: the practice shape scene's label.
            text_trials.push(TextTrial {
                id: "practice-shape-text".into(),
                scene: s.id.clone(),
                text: s.truth.labels[0].text.clone(),
                practice: true,
            });
        }
        push(r, &view, &mut scenes)?;
    }
    if recipe.label_pairs > 0 {
        let pair = deck.draw_pair();
        let at = SceneId {
            id: "practice-depth",
            model_name: &practice_name,
            view: &pv,
            seed: recipe.seed,
        };
        push(
            practice(depth_scene(&view, &at, [&pair[0], &pair[1]], f)),
            &view,
            &mut scenes,
        )?;
    }
    if !rejected.is_empty() && !recipe.skip_unfair {
        return Err(GenerateError::Unfair(rejected));
    }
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
    package.check()?;
    Ok(package)
}

/// Checks a scene as participants will see it, against the geometry and not against
/// its own stored numbers: it resolves in every method with the same geometry (camera,
/// label placement); its labels are legible and inside the image; every gauge point
/// passes [`check_gauge`] again on `map` (the first-surface map of the scene's view,
/// without labels) with the stored normal, and no label lies in front of it; every
/// label's distance to the visible surface is recomputed from its position, and a depth
/// scene's `closer`, margin and left/right order follow from those distances. Used on
/// every scene the generator makes and, through [`verify_package`], on every package
/// that is imported.
pub fn verify_scene(
    s: &PackageScene,
    model: &Arc<Model>,
    methods: &[Method],
    fairness: &Fairness,
    map: &SurfaceMap,
) -> std::result::Result<(), String> {
    let meshes = model.meshes.len() as u32;
    // A method changes how samples are shaded and composited, never where they are:
    // every method must resolve to the same camera and label placement, so one exact
    // reference answers for all of them.
    let mut scenes = Vec::with_capacity(methods.len());
    for &m in methods {
        let mut spec = s.spec.clone();
        spec.method = Some(m);
        scenes.push((m, Scene::with_model(spec, model.clone()).map_err(|e| e.to_string())?));
    }
    let Some((_, first)) = scenes.first() else {
        return Err("no methods to check".into());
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
            return Err(format!(
                "{} places the geometry differently from the other methods",
                m.name()
            ));
        }
    }
    if (map.width, map.height) != (first.width() as usize, first.height() as usize) {
        return Err("the surface map is not of this scene's view".into());
    }
    for l in &first.labels {
        if let Some(p) = label_problem(l, s.spec.size, fairness) {
            return Err(format!("label {:?}: {p}", l.text));
        }
    }
    let boxes: Vec<[f64; 4]> = first.labels.iter().filter_map(|l| l.bbox).collect();
    let reference = Reference::new(first);
    for g in &s.truth.gauges {
        let fresh = check_gauge(map, g.x as i64, g.y as i64, &boxes, fairness)
            .map_err(|p| format!("gauge ({}, {}) is unfair: {}", g.x, g.y, p.describe()))?;
        if (DVec3::from(fresh.normal) - DVec3::from(g.normal)).length() > 1e-9 {
            return Err(format!(
                "gauge ({}, {}): the stored normal is not the surface's",
                g.x, g.y
            ));
        }
        let samples = reference.samples(g.x as f64 + 0.5, g.y as f64 + 0.5);
        if samples.first().is_none_or(|f| f.mesh >= meshes) {
            return Err(format!(
                "gauge ({}, {}) is covered by a label or hits nothing",
                g.x, g.y
            ));
        }
    }
    // Each label's distance to the visible surface, from its position.
    let mv = first.camera.model_view();
    let mut distances = Vec::new();
    for t in &s.truth.labels {
        let Some(spec) = s.spec.labels.iter().find(|l| l.text == t.text) else {
            return Err(format!("the truth names a label {:?} the scene does not have", t.text));
        };
        let centre = mv.transform_point3(DVec3::from(spec.position));
        let Some([px, py, depth]) = first.camera.project_view(centre) else {
            return Err(format!("label {:?} is behind the camera", t.text));
        };
        let (ax, ay) = (t.anchor.x as usize, t.anchor.y as usize);
        if (px - (ax as f64 + 0.5)).abs() > 1e-6 || (py - (ay as f64 + 0.5)).abs() > 1e-6 {
            return Err(format!("label {:?} is not centred on its anchor pixel", t.text));
        }
        if ax >= map.width || ay >= map.height || !is_fair_anchor(map, ay * map.width + ax, fairness) {
            return Err(format!("label {:?} is centred where the surface is ambiguous", t.text));
        }
        let surface = map.at(ax, ay).expect("a fair anchor is on the model").depth;
        let distance = (depth - surface).abs();
        if distance < fairness.min_label_offset {
            return Err(format!("label {:?} lies on the surface", t.text));
        }
        if (distance - t.surface_distance).abs() > 1e-9 {
            return Err(format!(
                "label {:?} is {distance} from the surface, the truth says {}",
                t.text, t.surface_distance
            ));
        }
        distances.push((t.side, t.text.as_str(), distance));
    }
    if s.task == Task::Depth {
        let side = |sd: Side| distances.iter().find(|d| d.0 == Some(sd)).copied();
        let (Some(left), Some(right)) = (side(Side::Left), side(Side::Right)) else {
            return Err("a depth scene needs a left and a right label".into());
        };
        if Some(left.1) != s.left_text.as_deref() || Some(right.1) != s.right_text.as_deref() {
            return Err("leftText/rightText are not the labels on the left and the right".into());
        }
        if (left.2 - right.2).abs() < fairness.depth_margin {
            return Err("the labels' distances to the surface differ by less than the margin".into());
        }
        let closer = if left.2 < right.2 { Side::Left } else { Side::Right };
        if s.closer != Some(closer) {
            return Err(format!("closer is {:?}, but by geometry it is {closer:?}", s.closer));
        }
        let bbox = |text: &str| first.labels.iter().find(|l| l.text == text).and_then(|l| l.bbox);
        let (Some(l), Some(r)) = (bbox(left.1), bbox(right.1)) else {
            return Err("the depth scene's labels have no screen box".into());
        };
        if !(l[2] + fairness.left_right_gap_px <= r[0]) {
            return Err(format!(
                "left label ends at x = {:.1}, right begins at {:.1}",
                l[2], r[0]
            ));
        }
    }
    Ok(())
}

/// [`verify_scene`] for every scene of a package, with one first-surface map per view
/// (model file and camera). `load` gives the model of a file, as on disk now; the
/// package's blake3 of each model must match it.
pub fn verify_package(
    package: &StudyPackage,
    load: impl Fn(&str) -> Result<Arc<Model>>,
) -> std::result::Result<(), String> {
    package.check().map_err(|e| e.to_string())?;
    let fairness = &package.generator.recipe.fairness;
    let mut maps: BTreeMap<String, SurfaceMap> = BTreeMap::new();
    for s in &package.scenes {
        let info = package
            .models
            .iter()
            .find(|m| m.name == s.model_name)
            .ok_or_else(|| format!("scene {}: unknown model {:?}", s.id, s.model_name))?;
        if s.spec.model != info.file {
            return Err(format!(
                "scene {}: its spec renders {:?}, not {:?}",
                s.id, s.spec.model, info.file
            ));
        }
        let model = load(&info.file).map_err(|e| format!("model {}: {e}", info.name))?;
        if model.content_hash != info.blake3 {
            return Err(format!(
                "{} is not the file this package was made from (blake3 {}, the package says {}); \
                 regenerate the package for this model",
                info.file, model.content_hash, info.blake3
            ));
        }
        let mut plain = s.spec.clone();
        plain.labels.clear();
        let key = serde_json::to_string(&plain).expect("a spec serialises");
        if !maps.contains_key(&key) {
            let scene = Scene::with_model(plain, model.clone()).map_err(|e| format!("scene {}: {e}", s.id))?;
            maps.insert(key.clone(), SurfaceMap::new(&scene));
        }
        verify_scene(s, &model, &package.methods, fairness, &maps[&key])
            .map_err(|why| format!("scene {}: {why}", s.id))?;
    }
    Ok(())
}
