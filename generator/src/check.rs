//! Whether a scene is fair and answerable as participants will see it: the gauge
//! checks, [`check_scene`] (the last step of every placement and of `study import`),
//! and the package-wide verification and audit.

use super::*;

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

/// Why a scene fails its check: `kind` is what the tally of an unfair scene counts, and
/// `detail` says which label, gauge or method and by how much.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub kind: String,
    pub detail: String,
}

impl Problem {
    pub(crate) fn plain(why: impl Into<String>) -> Problem {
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

/// The order in which a scene's methods are rendered for its check: the most demanding
/// first (opaque: hidden or crossing labels), so that a failing candidate fails early.
pub(crate) fn check_order(m: &StudyMethod, labels: usize) -> u8 {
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
pub fn check_scene(s: &PackageScene, against: &Against<'_>) -> std::result::Result<BTreeMap<String, Looks>, Problem> {
    let Against {
        model,
        methods,
        fairness,
        map,
        geometry,
    } = *against;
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

/// What a scene is checked against: its model, the study's methods and fairness rules,
/// and its view's first-surface map and model geometry (one per view, shared by the
/// view's scenes).
#[derive(Clone, Copy)]
pub struct Against<'a> {
    pub model: &'a Arc<Model>,
    pub methods: &'a [StudyMethod],
    pub fairness: &'a Fairness,
    pub map: &'a SurfaceMap,
    pub geometry: &'a ModelGeometry,
}

/// [`check_scene`], and the looks the package stores for each label must be the ones its
/// stimuli show (a package made by a generator that measured nothing stores none).
pub fn verify_scene(s: &PackageScene, against: &Against<'_>) -> std::result::Result<(), Unverified> {
    let looks = check_scene(s, against).map_err(Unverified::Check)?;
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
        let against = Against {
            model: &model,
            methods: &package.methods,
            fairness,
            map,
            geometry,
        };
        verify_scene(s, &against).map_err(|why| Unverified::Scene {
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
