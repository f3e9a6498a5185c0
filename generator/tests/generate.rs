//! The generator against independent computations: the exact reference at every gauge
//! point, a brute-force distance to the silhouette, brute-force ray casting from each
//! label to the surface on every shipped model, and byte-identical reruns.

use std::path::PathBuf;
use std::sync::{Arc, OnceLock};

use diaphane_generator::*;
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::spec::Method;
use diaphane_renderer::{ModelRoot, Reference, Scene};
use glam::DVec3;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn models() -> &'static ModelRoot {
    static ROOT: OnceLock<ModelRoot> = OnceLock::new();
    ROOT.get_or_init(|| {
        let root = repo_root();
        Catalogue::load(&root.join("models/catalogue.json"))
            .unwrap()
            .ensure_generated(&root.join("models"))
            .unwrap();
        ModelRoot::new(root)
    })
}

fn recipe(json: serde_json::Value) -> Recipe {
    Recipe::from_json(&json.to_string()).unwrap()
}

fn bunny_and_gramicidin() -> &'static StudyPackage {
    static P: OnceLock<StudyPackage> = OnceLock::new();
    P.get_or_init(|| {
        let r = recipe(serde_json::json!({
            "models": ["models/bunny.obj", "models/gramicidin.obj"],
            "views": 2, "gauges": 4, "label_pairs": 2, "seed": 11, "size": [320, 320]
        }));
        generate(&r, models()).unwrap()
    })
}

fn model_of(p: &StudyPackage, s: &PackageScene) -> Arc<diaphane_renderer::geometry::Model> {
    let file = &p.models.iter().find(|m| m.name == s.model_name).unwrap().file;
    models().load(file).unwrap()
}

#[test]
fn the_package_has_what_the_recipe_asked_for() {
    let p = bunny_and_gramicidin();
    let tests: Vec<_> = p.scenes.iter().filter(|s| !s.practice).collect();
    let shape = tests.iter().filter(|s| s.task == Task::Shape).count();
    let depth = tests.iter().filter(|s| s.task == Task::Depth).count();
    assert_eq!((shape, depth), (2 * 2, 2 * 2 * 2));
    assert!(
        tests
            .iter()
            .filter(|s| s.task == Task::Shape)
            .all(|s| s.gauge_position.len() == 4)
    );
    assert_eq!(p.text_trials.iter().filter(|t| !t.practice).count(), 4);
    assert_eq!(p.text_trials.iter().filter(|t| t.practice).count(), 1);
    let practice: Vec<_> = p.scenes.iter().filter(|s| s.practice).map(|s| s.task).collect();
    // The text task's own label (`fresh`, the default) comes last.
    assert_eq!(practice, vec![Task::Shape, Task::Depth, Task::Text]);
    // The practice view is none of the test views.
    let pv = &p.scenes.iter().find(|s| s.practice).unwrap().view;
    assert!(tests.iter().all(|s| &s.view != pv));
    assert!(p.skipped.is_empty());
}

#[test]
fn ground_truth_matches_the_exact_reference_at_every_point() {
    let p = bunny_and_gramicidin();
    let mut checked = 0;
    for s in p.scenes.iter().filter(|s| s.task == Task::Shape) {
        let model = model_of(p, s);
        for method in [Method::Classic, Method::Ghosting] {
            let mut spec = s.spec.clone();
            spec.method = Some(method);
            let scene = Scene::with_model(spec, model.clone()).unwrap();
            let reference = Reference::new(&scene);
            for g in &s.truth.gauges {
                let first = reference.samples(g.x as f64 + 0.5, g.y as f64 + 0.5)[0];
                assert!(
                    (first.mesh as usize) < model.meshes.len(),
                    "{}: a label covers the gauge",
                    s.id
                );
                let n = first.normal;
                assert!(
                    (n - DVec3::from(g.normal)).length() < 1e-12,
                    "{} ({}, {})",
                    s.id,
                    g.x,
                    g.y
                );
                assert!((first.view_depth - g.depth).abs() < 1e-12);
                // Slant and tilt as the thesis defines them (eq. 2.12, 2.13).
                assert!((n.z.acos().to_degrees() - g.slant_deg).abs() < 1e-9);
                assert!((n.y.atan2(n.x).to_degrees() - g.tilt_deg).abs() < 1e-9);
                assert!(g.slant_deg <= p.generator.recipe.fairness.max_slant_deg);
                checked += 1;
            }
        }
    }
    assert_eq!(checked, 2 * (4 * 4 + 2));
}

/// Distance in pixels to the nearest pixel that is off the model or an edge,
/// by brute force (independent of the generator's distance transform).
fn brute_distance(map: &SurfaceMap, x: i64, y: i64) -> f64 {
    let mut best = f64::INFINITY;
    for j in 0..map.width * map.height {
        if map.edge[j] || map.first[j].is_none() {
            let (qx, qy) = ((j % map.width) as f64, (j / map.width) as f64);
            best = best.min(((qx - x as f64).powi(2) + (qy - y as f64).powi(2)).sqrt());
        }
    }
    let border = (x + 1).min(map.width as i64 - x).min(y + 1).min(map.height as i64 - y) as f64;
    best.min(border)
}

#[test]
fn a_gauge_moved_toward_the_silhouette_is_rejected_once_it_violates_the_margin() {
    let p = bunny_and_gramicidin();
    let fairness = &p.generator.recipe.fairness;
    let margin = fairness.silhouette_margin_px;
    let mut rejections = 0;
    for s in p.scenes.iter().filter(|s| s.task == Task::Shape) {
        let mut plain = s.spec.clone();
        plain.labels.clear();
        let scene = Scene::with_model(plain, model_of(p, s)).unwrap();
        let map = SurfaceMap::new(&scene);
        let boxes: Vec<[f64; 4]> = s.truth.labels.iter().map(|l| l.bbox).collect();
        for g in &s.truth.gauges {
            let (x0, y0) = (g.x as i64, g.y as i64);
            assert!(brute_distance(&map, x0, y0) >= margin);
            assert!((brute_distance(&map, x0, y0) - g.edge_distance_px).abs() < 1e-9);
            // The nearest edge pixel, and a walk toward it one pixel at a time.
            let target = (0..map.width * map.height)
                .filter(|&j| map.edge[j] || map.first[j].is_none())
                .min_by(|&a, &b| {
                    let d = |j: usize| ((j % map.width) as f64 - x0 as f64).hypot((j / map.width) as f64 - y0 as f64);
                    d(a).total_cmp(&d(b))
                })
                .unwrap();
            let (tx, ty) = ((target % map.width) as i64, (target / map.width) as i64);
            let (mut x, mut y) = (x0, y0);
            let mut rejected = false;
            while (x, y) != (tx, ty) {
                // One pixel along the longer axis of the remaining way.
                if (tx - x).abs() >= (ty - y).abs() {
                    x += (tx - x).signum();
                } else {
                    y += (ty - y).signum();
                }
                let d = brute_distance(&map, x, y);
                let verdict = check_gauge(&map, x, y, &boxes, fairness);
                if d < margin {
                    assert!(
                        matches!(
                            verdict,
                            Err(GaugeProblem::NearSilhouette) | Err(GaugeProblem::NotOnModel)
                        ),
                        "{} ({x}, {y}) at {d:.2} px must be rejected, got {verdict:?}",
                        s.id
                    );
                    rejected = true;
                    break;
                }
                assert_ne!(
                    verdict,
                    Err(GaugeProblem::NearSilhouette),
                    "{} ({x}, {y}) at {d:.2} px",
                    s.id
                );
            }
            assert!(
                rejected,
                "{}: the walk from ({x0}, {y0}) never crossed the margin",
                s.id
            );
            rejections += 1;
        }
    }
    assert_eq!(rejections, 4 * 4 + 2);
}

/// Every intersection parameter of the line `o + t·d` (any t) with the model's
/// triangles, by brute force in model coordinates (Möller–Trumbore, no BVH).
fn line_hits(model: &diaphane_renderer::geometry::Model, o: DVec3, d: DVec3) -> Vec<f64> {
    let mut ts = Vec::new();
    for mesh in &model.meshes {
        for t in &mesh.triangles {
            let [a, b, c] = t.map(|i| DVec3::from(model.model_position(mesh.positions[i as usize])));
            let (e1, e2) = (b - a, c - a);
            let p = d.cross(e2);
            let det = e1.dot(p);
            if det.abs() < 1e-300 {
                continue;
            }
            let s = o - a;
            let u = s.dot(p) / det;
            let q = s.cross(e1);
            let v = d.dot(q) / det;
            if u < 0.0 || v < 0.0 || u + v > 1.0 {
                continue;
            }
            ts.push(e2.dot(q) / det);
        }
    }
    ts
}

#[test]
fn depth_answers_hold_by_ray_casting_from_each_label_on_every_shipped_model() {
    let cat = Catalogue::load(&repo_root().join("models/catalogue.json")).unwrap();
    let files: Vec<String> = cat.models.iter().map(|m| format!("models/{}", m.file)).collect();
    assert!(files.len() >= 5);
    let r = recipe(serde_json::json!({
        "models": files, "views": 1, "gauges": 0, "label_pairs": 2, "seed": 5, "size": [512, 512]
    }));
    let p = generate(&r, models()).unwrap();
    let mut pairs = 0;
    for s in p.scenes.iter().filter(|s| s.task == Task::Depth) {
        let model = model_of(&p, s);
        let scene = Scene::with_model(s.spec.clone(), model.clone()).unwrap();
        let mv = scene.camera.model_view();
        let to_model = mv.inverse();
        // Towards the eye, in model coordinates, and the model → fitted length scale.
        let towards_eye = to_model.transform_vector3(DVec3::Z).normalize();
        let scale = mv.transform_vector3(towards_eye).length();
        let distance = |text: &str| {
            let label = s.spec.labels.iter().find(|l| l.text == text).unwrap();
            let o = DVec3::from(label.position);
            let hits = line_hits(&model, o, towards_eye);
            // The visible surface is the hit nearest the eye: the largest t.
            let front = hits.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            assert!(front.is_finite(), "{}: no surface under {text}", s.id);
            let d = front.abs() * scale;
            let truth = s.truth.labels.iter().find(|l| l.text == text).unwrap();
            assert!(
                (d - truth.surface_distance).abs() < 1e-6,
                "{} {text}: ray cast {d} vs package {}",
                s.id,
                truth.surface_distance
            );
            d
        };
        let (l, r) = (
            distance(s.left_text.as_ref().unwrap()),
            distance(s.right_text.as_ref().unwrap()),
        );
        let closer = if l < r { Side::Left } else { Side::Right };
        assert_eq!(Some(closer), s.closer, "{}", s.id);
        assert!((l - r).abs() >= p.generator.recipe.fairness.depth_margin, "{}", s.id);
        // Left is left on screen.
        let lb = s.truth.labels.iter().find(|t| t.side == Some(Side::Left)).unwrap().bbox;
        let rb = s
            .truth
            .labels
            .iter()
            .find(|t| t.side == Some(Side::Right))
            .unwrap()
            .bbox;
        assert!(lb[2] < rb[0]);
        pairs += 1;
    }
    assert_eq!(pairs, (files.len() + 1) * 2 - 1, "two per model and one practice pair");
}

/// Equal texts, or a failure that shows the first line that differs (not two megabytes
/// of bytes).
fn assert_same_text(a: &str, b: &str) {
    if let Some((i, (x, y))) = a.lines().zip(b.lines()).enumerate().find(|(_, (x, y))| x != y) {
        panic!("line {}: {x:?} vs {y:?}", i + 1);
    }
    assert_eq!(a.len(), b.len(), "one text is a prefix of the other");
}

#[test]
fn the_same_recipe_and_seed_give_the_same_bytes() {
    let r = recipe(serde_json::json!({
        "models": ["models/suzanne.obj"], "views": 2, "gauges": 3, "label_pairs": 1, "seed": 42, "size": [320, 320]
    }));
    let text = |p: &StudyPackage| String::from_utf8(p.to_json_bytes()).unwrap();
    let a = text(&generate(&r, models()).unwrap());
    let b = text(&generate(&r, models()).unwrap());
    assert_same_text(&a, &b);
    let mut other = r.clone();
    other.seed = 43;
    assert_ne!(a, text(&generate(&other, models()).unwrap()));
    // And the bytes read back as the same package.
    let back = StudyPackage::from_json(&a).unwrap();
    assert_same_text(&text(&back), &a);
}

#[test]
fn a_scene_that_cannot_be_fair_is_reported_not_emitted() {
    let mut r = recipe(serde_json::json!({
        "models": ["models/bunny.obj"], "views": 1, "gauges": 4, "label_pairs": 1, "seed": 1, "size": [256, 256]
    }));
    // Four gauges 300 px apart cannot fit in a 256 px image.
    r.fairness.gauge_spacing_px = 300.0;
    r.fairness.attempts = 20;
    match generate(&r, models()) {
        Err(GenerateError::Unfair(rejected)) => {
            let ids: Vec<&str> = rejected.iter().map(|x| x.scene.as_str()).collect();
            assert_eq!(ids, vec!["bunny-v1-shape", "practice-shape"]);
            assert!(
                rejected[0].reason.contains("gauge points fit"),
                "{}",
                rejected[0].reason
            );
            let message = GenerateError::Unfair(rejected).to_string();
            assert!(message.contains("nothing was written"), "{message}");
        }
        other => panic!("expected unfair scenes, got {other:?}"),
    }
    r.skip_unfair = true;
    let p = generate(&r, models()).unwrap();
    assert_eq!(p.skipped.len(), 2);
    assert!(p.scenes.iter().all(|s| s.task == Task::Depth));
    assert!(p.text_trials.is_empty());
}

#[test]
fn a_tampered_package_is_refused_with_the_reason() {
    let p = bunny_and_gramicidin();
    let text = String::from_utf8(p.to_json_bytes()).unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    let depth = doc["scenes"]
        .as_array()
        .unwrap()
        .iter()
        .position(|s| s["task"] == "depth")
        .unwrap();
    let flip = |c: &serde_json::Value| if c == "left" { "right" } else { "left" };
    let mut wrong = doc.clone();
    wrong["scenes"][depth]["closer"] = flip(&doc["scenes"][depth]["closer"]).into();
    let e = StudyPackage::from_json(&wrong.to_string()).unwrap_err().to_string();
    assert!(e.contains("closer"), "{e}");
    let mut with_method = doc.clone();
    with_method["scenes"][0]["spec"]["method"] = "ghosting".into();
    let e = StudyPackage::from_json(&with_method.to_string())
        .unwrap_err()
        .to_string();
    assert!(e.contains("must not set a method"), "{e}");
    doc["slug"] = "Bad Slug".into();
    let e = StudyPackage::from_json(&doc.to_string()).unwrap_err().to_string();
    assert!(e.contains("slug"), "{e}");
    let e = StudyPackage::from_json("{\"format\": 3}").unwrap_err().to_string();
    assert!(e.contains("format"), "{e}");
}

fn load(file: &str) -> diaphane_generator::Result<Arc<diaphane_renderer::geometry::Model>> {
    Ok(models().load(file)?)
}

#[test]
fn a_package_passes_its_own_verification_and_edits_that_break_the_truth_do_not() {
    let p = bunny_and_gramicidin();
    verify_package(p, load).unwrap();
    let depth = p
        .scenes
        .iter()
        .position(|s| s.task == Task::Depth && !s.practice)
        .unwrap();
    let shape = p
        .scenes
        .iter()
        .position(|s| s.task == Task::Shape && !s.practice)
        .unwrap();
    let fails = |edit: &dyn Fn(&mut StudyPackage), expected: &str| {
        let mut q = p.clone();
        edit(&mut q);
        let e = verify_package(&q, load).unwrap_err().to_string();
        assert!(e.contains(expected), "expected {expected:?} in: {e}");
    };
    // A label moved toward the viewer: its stored distance is no longer true.
    fails(
        &|q| {
            // Along the line of sight, so that it stays centred on its pixel.
            let s = &mut q.scenes[depth];
            let scene = Scene::resolve(s.spec.clone(), models()).unwrap();
            let mv = scene.camera.model_view();
            let towards_eye = mv.inverse().transform_vector3(DVec3::Z).normalize();
            let per_fitted_unit = 1.0 / mv.transform_vector3(towards_eye).length();
            let l = &mut s.spec.labels[0];
            l.position = (DVec3::from(l.position) + towards_eye * 0.05 * per_fitted_unit).into();
        },
        "from the surface, the truth says",
    );
    // The answer flipped.
    fails(
        &|q| {
            let s = &mut q.scenes[depth];
            let flipped = if s.closer == Some(Side::Left) {
                Side::Right
            } else {
                Side::Left
            };
            s.closer = Some(flipped);
            // Keep the package's own numbers consistent with the flip, so that only the
            // geometry can tell.
            for t in &mut s.truth.labels {
                t.surface_distance = if t.side == Some(flipped) { 0.5 } else { 1.0 };
            }
        },
        "the truth says",
    );
    // A gauge moved onto the silhouette (and its truth with it).
    fails(
        &|q| {
            let s = &mut q.scenes[shape];
            s.gauge_position[0] = Pixel { x: 0, y: 0 };
            s.truth.gauges[0].x = 0;
            s.truth.gauges[0].y = 0;
        },
        "is unfair",
    );
    // A normal that is not the surface's.
    fails(
        &|q| {
            let g = &mut q.scenes[shape].truth.gauges[0];
            g.normal = [0.0, 0.0, 1.0];
        },
        "not the surface's",
    );
    // Fairness rules switched off in the package are refused, not obeyed.
    fails(
        &|q| q.generator.recipe.fairness.left_right_gap_px = -1e9,
        "left_right_gap_px",
    );
    // A model that is not the file the package was made from.
    fails(
        &|q| q.models[0].blake3 = "0".repeat(64),
        "not the file this package was made from",
    );
}

/// Seeds 10 and 11 of this recipe used to stop with "failed its own check: label …
/// lies on the surface": placement and verification disagreed at the boundary of
/// `min_label_offset`. Placement now ends with the verifier's own check and re-places
/// until it passes, so the generator never fails its own check; and import agrees.
#[test]
fn placement_ends_with_the_verifiers_own_check_and_never_fails_it() {
    for seed in [10, 11] {
        let r = recipe(serde_json::json!({
            "models": ["models/suzanne.obj", "models/bunny.obj", "models/adr1.obj"],
            "views": 2, "gauges": 6, "label_pairs": 2, "seed": seed
        }));
        let p = generate(&r, models()).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
        assert!(p.skipped.is_empty());
        // Per model and view: a shape scene, two depth scenes and the text task's own.
        assert_eq!(p.scenes.iter().filter(|s| !s.practice).count(), 3 * 2 * 4);
        verify_package(&p, load).unwrap_or_else(|e| panic!("seed {seed}: {e}"));
    }
}

/// Every label of a generated package, measured in every method's stimulus, looks as
/// the thesis says it must there: text readable in labels-over, classic and ghosting and
/// hidden in opaque; depth labels readable, and crossing the surface in opaque (partly
/// seen). The package stores what its stimuli showed.
#[test]
fn every_label_looks_in_every_method_as_the_thesis_demands() {
    let p = bunny_and_gramicidin();
    let audit = audit_package(p, load).unwrap();
    let labels: usize = p.scenes.iter().map(|s| s.spec.labels.len()).sum();
    assert_eq!(audit.len(), labels * p.methods.len());
    for a in &audit {
        assert!(a.problem.is_none(), "{a:?}");
        let stored = &p
            .scenes
            .iter()
            .find(|s| s.id == a.scene)
            .unwrap()
            .truth
            .labels
            .iter()
            .find(|t| t.text == a.label)
            .unwrap()
            .looks[&a.method];
        assert_eq!((stored.seen, stored.contrast), (a.seen, a.contrast), "{a:?}");
    }
    let of = |task: Task, method: &'static str| audit.iter().filter(move |a| a.task == task && a.method == method);
    assert!(of(Task::Shape, "opaque").all(|a| a.seen <= visibility::HIDDEN_MAX_SEEN));
    assert!(of(Task::Depth, "opaque").all(|a| a.seen > 0.0 && a.seen < 1.0));
    assert!(
        of(Task::Depth, "labels-over").all(|a| a.seen == 1.0),
        "labels on top are seen whole"
    );
    for m in ["classic", "ghosting"] {
        assert!(
            of(Task::Shape, m)
                .chain(of(Task::Depth, m))
                .all(|a| a.seen >= visibility::READABLE_SEEN)
        );
    }
}

/// Depth pairs are side by side: the left box ends left of the right box's start, and
/// their centres are no farther apart vertically than horizontally.
#[test]
fn depth_labels_are_side_by_side() {
    let p = bunny_and_gramicidin();
    let mut pairs = 0;
    for s in p.scenes.iter().filter(|s| s.task == Task::Depth) {
        let side = |sd: Side| s.truth.labels.iter().find(|t| t.side == Some(sd)).unwrap().bbox;
        let (l, r) = (side(Side::Left), side(Side::Right));
        let dx = (r[0] + r[2] - l[0] - l[2]) / 2.0;
        let dy = ((r[1] + r[3] - l[1] - l[3]) / 2.0).abs();
        assert!(l[2] + p.generator.recipe.fairness.left_right_gap_px <= r[0], "{}", s.id);
        assert!(dx >= dy, "{}: dx {dx} dy {dy}", s.id);
        pairs += 1;
    }
    assert_eq!(pairs, 2 * 2 * 2 + 1);
}

/// A view that the frame cuts off (zoomed in past the model's bounding sphere) is
/// reported with the reason, for every scene of it; with every scene skipped nothing is
/// left to ask, so the reasons are the error rather than an empty package.
#[test]
fn a_model_cut_off_by_the_frame_is_reported() {
    let mut r = recipe(serde_json::json!({
        "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 1, "seed": 3, "size": [160, 160],
        "zoom": 2.0, "skip_unfair": true
    }));
    r.fairness.attempts = 10;
    match generate(&r, models()) {
        Err(GenerateError::Unfair(skipped)) => {
            assert_eq!(skipped.len(), 4);
            assert!(skipped.iter().all(|x| x.reason.contains("cut off")), "{skipped:?}");
        }
        other => panic!(
            "every scene skipped, with the reason: {:?}",
            other.map(|p| p.scenes.len())
        ),
    }
}

/// Import measures the stimuli again: a package whose labels no longer look as their
/// method demands (here a depth label pushed behind the surface, its truth edited to
/// match), or whose stored looks are not its stimuli's, is refused with the reason.
#[test]
fn import_refuses_labels_that_do_not_look_as_their_method_demands() {
    let p = bunny_and_gramicidin();
    let depth = p
        .scenes
        .iter()
        .position(|s| s.task == Task::Depth && !s.practice)
        .unwrap();
    let mut q = p.clone();
    {
        let s = &mut q.scenes[depth];
        let scene = Scene::resolve(s.spec.clone(), models()).unwrap();
        let mv = scene.camera.model_view();
        let towards_eye = mv.inverse().transform_vector3(DVec3::Z).normalize();
        let per_fitted_unit = 1.0 / mv.transform_vector3(towards_eye).length();
        let text = s.spec.labels[0].text.clone();
        let l = &mut s.spec.labels[0];
        l.position = (DVec3::from(l.position) - towards_eye * 0.4 * per_fitted_unit).into();
        let t = s.truth.labels.iter_mut().find(|t| t.text == text).unwrap();
        t.depth += 0.4;
        t.surface_distance = (t.depth - t.surface_depth).abs();
        let (l, r) = (
            s.truth
                .labels
                .iter()
                .find(|t| t.side == Some(Side::Left))
                .unwrap()
                .surface_distance,
            s.truth
                .labels
                .iter()
                .find(|t| t.side == Some(Side::Right))
                .unwrap()
                .surface_distance,
        );
        s.closer = Some(if l < r { Side::Left } else { Side::Right });
    }
    let e = verify_package(&q, load).unwrap_err().to_string();
    assert!(
        e.contains("in opaque") || e.contains("in classic") || e.contains("in ghosting"),
        "{e}"
    );
    let mut q = p.clone();
    let look = q.scenes[depth].truth.labels[0].looks.get_mut("classic").unwrap();
    look.seen -= 0.01;
    let e = verify_package(&q, load).unwrap_err().to_string();
    assert!(e.contains("its stimulus shows"), "{e}");
}

/// The committed demo: every one of its trials is answerable where the thesis says it
/// must be, measured on the stimuli as they are served.
#[test]
fn every_trial_of_the_committed_demo_is_answerable() {
    let text = std::fs::read_to_string(repo_root().join("studies/demo/study.json")).unwrap();
    let p = StudyPackage::from_json(&text).unwrap();
    let audit = audit_package(&p, load).unwrap();
    let failing: Vec<&LabelAudit> = audit.iter().filter(|a| a.problem.is_some()).collect();
    assert!(failing.is_empty(), "{failing:#?}");
    assert_eq!(
        audit.len(),
        (4 + 1) * 4 + (16 + 1 + 1) * 2 * 4 + (4 + 1) * 4,
        "every label of every scene in every method (the shape check has none, the depth check two, \
         each text scene one)"
    );
}

/// Attention checks: instructed, never first in their part, outside the conditions the
/// Latin square orders, and verified as strictly as every other scene.
#[test]
fn attention_checks_are_instructed_placed_after_a_trial_and_verified() {
    let r = recipe(serde_json::json!({
        "models": ["models/bunny.obj", "models/gramicidin.obj"],
        "views": 1, "gauges": 2, "label_pairs": 2, "seed": 5, "size": [320, 320],
        "attention_checks": 2
    }));
    let p = generate(&r, models()).unwrap();
    let checks: Vec<&PackageScene> = p.scenes.iter().filter(|s| s.attention_check).collect();
    assert_eq!(checks.iter().filter(|s| s.task == Task::Shape).count(), 2);
    assert_eq!(checks.iter().filter(|s| s.task == Task::Depth).count(), 2);
    for s in &checks {
        let n = diaphane_generator::package::test_trials_of(&p.scenes, s.task);
        let after = s.after_trials.unwrap();
        assert!((1..=n as u32).contains(&after), "{}: after {after} of {n}", s.id);
        assert!(!s.practice && s.instruction.is_some());
        match s.task {
            Task::Shape => {
                assert_eq!(s.truth.gauges.len(), 1);
                assert_eq!(s.truth.gauges[0].normal, [0.0, 0.0, 1.0]);
                assert!(s.spec.labels.is_empty());
                assert!(f64::from(s.truth.gauges[0].y) <= ATTENTION_NOTE_TOP * 320.0);
            }
            Task::Depth => {
                let closer = s.closer.unwrap();
                let named = s.truth.labels.iter().find(|t| t.side == Some(closer)).unwrap();
                assert_eq!(
                    s.instruction.as_deref(),
                    Some(depth_check_instruction(Default::default(), &named.text).as_str())
                );
                assert!(
                    s.truth.labels.iter().all(|t| t.bbox[3] <= ATTENTION_NOTE_TOP * 320.0),
                    "below the note"
                );
                let front = s.truth.labels.iter().find(|t| t.side != Some(closer)).unwrap();
                assert!(
                    front.depth <= front.surface_depth - ATTENTION_MIN_CLEARANCE,
                    "{front:?}"
                );
                // Readable in every method, opaque included.
                for m in &p.methods {
                    let look = &front.looks[m.name()];
                    assert!(
                        look.seen >= 0.9 && look.contrast >= 0.15,
                        "{} in {}: {look:?}",
                        front.text,
                        m.name()
                    );
                }
            }
            Task::Text => unreachable!("an attention check is never a text scene"),
        }
    }
    // Two checks of a part never share a place.
    for task in [Task::Shape, Task::Depth] {
        let mut after: Vec<u32> = checks
            .iter()
            .filter(|s| s.task == task)
            .map(|s| s.after_trials.unwrap())
            .collect();
        after.dedup();
        assert_eq!(after.len(), 2);
    }
    // The checks are on the practice model, which is no test condition: the test
    // models, and so the Latin square, are those of the package without checks.
    let mut without = p.clone();
    without.scenes.retain(|s| !s.attention_check);
    assert_eq!(p.trials_outside_practice(), without.trials_outside_practice());
    verify_package(&p, load).unwrap();
    // Tampering is refused with the reason.
    let mut first = p.clone();
    first
        .scenes
        .iter_mut()
        .find(|s| s.attention_check)
        .unwrap()
        .after_trials = Some(0);
    assert!(first.check().unwrap_err().to_string().contains("never opens its part"));
    let mut answer = p.clone();
    let s = answer
        .scenes
        .iter_mut()
        .find(|s| s.attention_check && s.task == Task::Shape)
        .unwrap();
    s.truth.gauges[0].normal = [0.6, 0.0, 0.8];
    assert!(answer.check().unwrap_err().to_string().contains("[0, 0, 1]"));
    let mut plain = p.clone();
    let s = plain.scenes.iter_mut().find(|s| !s.attention_check).unwrap();
    s.instruction = Some("press left".into());
    assert!(plain.check().is_err());
}

proptest::proptest! {
    #[test]
    fn attention_places_are_distinct_never_first_and_seeded(seed in 0u64..1_000_000, n in 0usize..64, k in 0u32..9) {
        for task in [Task::Shape, Task::Depth] {
            let places = attention_places(seed, task, n, k);
            proptest::prop_assert_eq!(places.len(), (k as usize).min(n));
            proptest::prop_assert!(places.iter().all(|&a| a >= 1 && a as usize <= n));
            proptest::prop_assert!(places.windows(2).all(|w| w[0] < w[1]));
            proptest::prop_assert_eq!(&places, &attention_places(seed, task, n, k));
        }
    }
}

#[test]
fn methods_of_ones_own_are_generated_verified_and_stored_resolved() {
    let r = recipe(serde_json::json!({
        "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 1, "seed": 5, "size": [256, 256],
        "methods": [
            "ghosting",
            {"name": "context-preserving", "opacity": "bruckner(dP=2, sP=2.5)"},
            {"name": "flat-opaque", "from": "opaque", "shading": {"model": "unlit"}},
        ]
    }));
    let p = generate(&r, models()).unwrap();
    let names: Vec<&str> = p.methods.iter().map(|m| m.name()).collect();
    assert_eq!(names, ["ghosting", "context-preserving", "flat-opaque"]);
    // Stored resolved: every default written out, so later defaults cannot change it.
    let text = String::from_utf8(p.to_json_bytes()).unwrap();
    let back = StudyPackage::from_json(&text).unwrap();
    assert_eq!(back.methods, p.methods);
    let stored: serde_json::Value = serde_json::from_str(&text).unwrap();
    let own = &stored["methods"][1];
    for field in [
        "opacity",
        "shading",
        "layers",
        "labels_on_top",
        "selective_transparency",
        "material",
    ] {
        assert!(own.get(field).is_some(), "{field} is written out: {own}");
    }
    // The derived demands held in each stimulus: the opaque one of one's own hides
    // the shape scene's label, as the thesis's opaque does.
    let rows = audit_package(&p, |f| Ok(models().load(f)?)).unwrap();
    assert!(rows.iter().all(|r| r.problem.is_none()));
    let shape_flat: Vec<_> = rows
        .iter()
        .filter(|r| r.method == "flat-opaque" && r.task == Task::Shape)
        .collect();
    assert!(!shape_flat.is_empty() && shape_flat.iter().all(|r| r.demand == "hidden"));
    assert!(
        rows.iter()
            .filter(|r| r.method == "context-preserving")
            .all(|r| r.demand == "readable")
    );
    // The stimulus hash covers the definition: two own methods that differ in one
    // parameter render different stimuli.
    let s = &p.scenes[0];
    let hash = |m: &diaphane_renderer::StudyMethod| Scene::resolve(m.applied(&s.spec), models()).unwrap().content_hash;
    let mut other = p.methods[1].clone();
    if let diaphane_renderer::StudyMethod::Own(o) = &mut other {
        o.description = "a description is no appearance".into();
    }
    assert_eq!(hash(&other), hash(&p.methods[1]), "the description is not rendered");
    let changed = diaphane_renderer::StudyMethod::from_value(&serde_json::json!(
        {"name": "context-preserving", "opacity": "bruckner(dP=2, sP=2.4)"}
    ))
    .unwrap();
    assert_ne!(hash(&changed), hash(&p.methods[1]));
}

#[test]
fn a_method_whose_labels_cannot_meet_their_demand_is_named_with_their_looks() {
    // Opaque, but one layer: a label behind the surface is never drawn, so nothing is
    // opaque's look and the labels must be readable, which no placement can make them.
    let r = recipe(serde_json::json!({
        "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 0, "seed": 5, "size": [256, 256],
        "methods": ["classic", {"name": "one-layer", "opacity": 1, "layers": {"max": 1}}],
        "fairness": {"attempts": 40}
    }));
    let e = generate(&r, models()).unwrap_err().to_string();
    assert!(e.contains("in one-layer, a label is not readable"), "{e}");
}

#[test]
fn a_recipes_methods_are_checked_with_their_paths() {
    let bad = |methods: serde_json::Value| {
        Recipe::from_json(&serde_json::json!({"models": ["models/bunny.obj"], "methods": methods}).to_string())
            .unwrap_err()
            .to_string()
    };
    let e = bad(serde_json::json!(["classic", "ghosting", {"name": "x", "opacity": "fog(dP=-1)"}]));
    assert!(e.contains("methods[2]") && e.contains("opacity"), "{e}");
    let e = bad(serde_json::json!(["classic", {"name": "classic", "from": "classic"}]));
    assert!(e.contains("preset"), "{e}");
    let e = bad(serde_json::json!([{"name": "a"}, {"name": "a", "opacity": 1}]));
    assert!(e.contains("listed twice"), "{e}");
    let e = bad(serde_json::json!(
        (0..17)
            .map(|i| format!("m{i}"))
            .map(|n| serde_json::json!({"name": n}))
            .collect::<Vec<_>>()
    ));
    assert!(e.contains("1–16"), "{e}");
    assert!(bad(serde_json::json!([])).contains("methods"));
}

/// Every word a scene other than `except` shows.
fn words_elsewhere<'a>(p: &'a StudyPackage, except: &str) -> Vec<&'a str> {
    p.scenes
        .iter()
        .filter(|s| s.id != except)
        .flat_map(|s| s.spec.labels.iter().map(|l| l.text.as_str()))
        .collect()
}

/// The text task's two modes (docs/generator.md, "The text task"): `thesis` retypes the
/// shape scene's label and both labels of each depth scene on the stimuli already
/// answered; `fresh` (the default) retypes a word of its own, placed on the same model
/// and view and verified as its method demands, that appears nowhere else. Both modes
/// make the same shape and depth scenes.
#[test]
fn the_text_task_is_made_as_the_thesis_ran_it_or_with_words_never_seen_before() {
    let base = serde_json::json!({
        "models": ["models/bunny.obj"], "views": 1, "gauges": 2, "label_pairs": 2, "seed": 21, "size": [256, 256]
    });
    let with = |mode: Option<&str>| {
        let mut r = base.clone();
        if let Some(m) = mode {
            r["text_task"] = serde_json::json!(m);
        }
        generate(&recipe(r), models()).unwrap()
    };
    let thesis = with(Some("thesis"));
    let fresh = with(Some("fresh"));
    assert_eq!(with(None), fresh, "a recipe without the field gets fresh");
    assert_eq!(
        fresh.generator.recipe.text_task,
        Some(TextTask::Fresh),
        "the package states its mode"
    );
    assert_eq!(thesis.generator.recipe.text_task, Some(TextTask::Thesis));

    // The same shape and depth scenes in both modes.
    let others =
        |p: &StudyPackage| -> Vec<PackageScene> { p.scenes.iter().filter(|s| s.task != Task::Text).cloned().collect() };
    assert_eq!(others(&thesis), others(&fresh));

    // thesis: 1 shape label + 2 depth scenes × 2 labels, on those very scenes.
    let tests: Vec<&TextTrial> = thesis.text_trials.iter().filter(|t| !t.practice).collect();
    assert_eq!(tests.len(), 1 + 2 * 2);
    assert!(thesis.scenes.iter().all(|s| s.task != Task::Text));
    for t in &tests {
        let scene = thesis.scenes.iter().find(|s| s.id == t.scene).unwrap();
        match scene.task {
            Task::Shape => assert_eq!(t.side, None),
            Task::Depth => {
                let side = t.side.expect("a depth label is asked for by its side");
                let label = scene.truth.labels.iter().find(|l| l.side == Some(side)).unwrap();
                assert_eq!(label.text, t.text);
            }
            Task::Text => unreachable!(),
        }
        assert!(
            words_elsewhere(&thesis, "").contains(&t.text.as_str()),
            "the word was seen in its scene"
        );
    }

    // fresh: one per shape scene (and the practice), each on a scene of its own.
    assert_eq!(fresh.text_trials.iter().filter(|t| !t.practice).count(), 1);
    assert_eq!(fresh.text_trials.iter().filter(|t| t.practice).count(), 1);
    for t in &fresh.text_trials {
        let scene = fresh.scenes.iter().find(|s| s.id == t.scene).unwrap();
        assert_eq!(scene.task, Task::Text);
        assert_eq!(scene.practice, t.practice);
        assert!(scene.truth.gauges.is_empty() && scene.truth.labels.len() == 1);
        assert!(
            !words_elsewhere(&fresh, &scene.id).contains(&t.text.as_str()),
            "{:?} is seen nowhere else in the session",
            t.text
        );
        // The same geometry as the shape scene of its view.
        let shape = fresh
            .scenes
            .iter()
            .find(|s| s.task == Task::Shape && s.practice == t.practice)
            .unwrap();
        assert_eq!((&scene.model_name, &scene.view), (&shape.model_name, &shape.view));
        assert_eq!(scene.spec.camera, shape.spec.camera);
    }
    // Both verified and audited as every other scene: the label is readable in each
    // transparent method and hidden in opaque.
    for p in [&thesis, &fresh] {
        verify_package(p, load).unwrap();
        let audit = audit_package(p, load).unwrap();
        assert!(audit.iter().all(|a| a.problem.is_none()), "{audit:#?}");
        let text_labels: Vec<&LabelAudit> = audit.iter().filter(|a| a.task == Task::Text).collect();
        if p == &fresh {
            assert_eq!(text_labels.len(), 2 * p.methods.len());
            assert!(
                text_labels.iter().any(|a| a.method == "opaque" && a.demand == "hidden"),
                "{text_labels:#?}"
            );
        }
    }

    // A package whose depth text trial does not say which label is refused.
    let mut broken = thesis.clone();
    let t = broken.text_trials.iter_mut().find(|t| t.side.is_some()).unwrap();
    t.side = None;
    let e = broken.check().unwrap_err().to_string();
    assert!(e.contains("by its side"), "{e}");
    // And a text scene that no text trial shows.
    let mut broken = fresh.clone();
    broken.text_trials.retain(|t| t.practice);
    let e = broken.check().unwrap_err().to_string();
    assert!(e.contains("text scene"), "{e}");
}
