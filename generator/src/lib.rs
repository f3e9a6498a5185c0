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

mod check;
mod place;
mod view;

pub use check::*;
pub use place::*;
pub use view::*;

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
                let at = SceneId::new(&id, &name, v, recipe, methods);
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
                let at = SceneId::new(&id, &name, v, recipe, methods);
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
        let at = SceneId::new("practice-shape", &practice_name, &pv, recipe, methods);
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
        let at = SceneId::new("practice-depth", &practice_name, &pv, recipe, methods);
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
                let at = SceneId::new(&id, &practice_name, &pv, recipe, methods);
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
        let at = SceneId::new(&id, model_name, &t.view, recipe, methods);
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
