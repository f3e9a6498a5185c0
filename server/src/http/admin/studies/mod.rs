//! Studies in the dashboard: the list, creating one (uploading a package or running the
//! generator on a recipe: the result is a draft to preview), its overview (design,
//! parts, Latin-square fill, participants, settings, members), and previews of its
//! stimuli rendered on demand.

use std::collections::HashMap;
use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::extract::{Form, Multipart, Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use diaphane_generator::{StudyPackage, Task};
use diaphane_renderer::spec::Method;
use diaphane_renderer::{Scene, SceneSpec};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html, see_other};
use crate::http::{ApiError, AppState};
use crate::store::{
    Experimenter, ParticipantState, Role, StoreError, StudySettings, StudyStatus, StudySummary, parse_rfc3339, rfc3339,
    unix_now,
};
use diaphane_study::plan::{Part, latin_rows, plan, test_models};

mod changes;
mod overview;
mod previews;

pub use changes::*;
pub use overview::*;
pub use previews::*;

fn internal(e: impl std::fmt::Display) -> HtmlError {
    HtmlError(ApiError::Internal(e.to_string()))
}

fn invalid(e: impl std::fmt::Display) -> HtmlError {
    HtmlError(ApiError::Invalid(e.to_string()))
}

#[derive(Template)]
#[template(path = "admin/studies.html")]
struct StudiesPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    studies: Vec<StudySummary>,
    recipe: String,
    models: Vec<String>,
    methods: Vec<MethodChoice>,
    /// Why the last generation failed, at its field (the form keeps what was written).
    problem: Option<FormProblem>,
}

/// A form that could not be done, said at the field it is about, with what the field
/// may hold instead where there is a list (`offered`: the models that exist).
pub(super) struct FormProblem {
    /// `recipe`, `slug`, `models` or `methods`.
    pub field: &'static str,
    pub message: String,
    pub offered: Vec<String>,
    /// A page that resolves it (the confirmation that deletes a draft of the same slug).
    pub fix: Option<(String, String)>,
}

impl FormProblem {
    fn at(field: &'static str, message: impl std::fmt::Display) -> FormProblem {
        FormProblem {
            field,
            message: message.to_string(),
            offered: Vec::new(),
            fix: None,
        }
    }
}

/// A method the create form offers: a preset, or a saved method (one's own, or shared
/// with a study one is on), with its thumbnail.
pub(super) struct MethodChoice {
    /// The form value: `preset:<name>` or `saved:<id>`.
    pub value: String,
    pub name: String,
    pub note: String,
    pub thumbnail: String,
    /// Ticked when the page opens (none: a recipe's own `"methods"`, or the four
    /// presets, apply until something is ticked).
    pub ticked: bool,
}

async fn method_choices(state: &AppState, me: &Experimenter) -> Result<Vec<MethodChoice>, HtmlError> {
    let mut out: Vec<MethodChoice> = Method::ALL
        .iter()
        .map(|m| MethodChoice {
            value: format!("preset:{}", m.name()),
            name: m.name().into(),
            note: "the thesis's preset".into(),
            thumbnail: format!("/admin/methods/preset/{}/thumbnail.png", m.name()),
            ticked: false,
        })
        .collect();
    for m in state.store.methods_of(me.id).await? {
        out.push(MethodChoice {
            value: format!("saved:{}", m.id),
            name: m.name.clone(),
            note: if m.description.is_empty() {
                "yours".into()
            } else {
                crate::store::cut(&m.description, 120)
            },
            thumbnail: format!("/admin/studio/methods/{}/thumbnail.png", m.id),
            ticked: false,
        });
    }
    for sh in state.store.methods_shared_with(me.id).await? {
        if out.iter().any(|c| c.value == format!("saved:{}", sh.method.id)) {
            continue;
        }
        out.push(MethodChoice {
            value: format!("saved:{}", sh.method.id),
            name: sh.method.name.clone(),
            note: format!("shared by {} with {}", sh.owner_email, sh.study_slug),
            thumbnail: format!("/admin/studio/methods/{}/thumbnail.png", sh.method.id),
            ticked: false,
        });
    }
    Ok(out)
}

/// The methods ticked in the create form, in the form's order, as a study's methods: a
/// saved method becomes a method of one's own under its name, its spec's appearance
/// fields resolved ([`diaphane_renderer::OwnMethod::from_spec`]).
async fn ticked_methods(
    state: &AppState,
    me: &Experimenter,
    ticked: &[&str],
) -> Result<Vec<diaphane_renderer::StudyMethod>, HtmlError> {
    use diaphane_renderer::{OwnMethod, StudyMethod};
    let mut out = Vec::new();
    for t in ticked {
        if let Some(name) = t.strip_prefix("preset:") {
            let m = Method::ALL
                .into_iter()
                .find(|m| m.name() == name)
                .ok_or_else(|| invalid(format!("no preset {:?}", crate::store::cut(name, 40))))?;
            out.push(StudyMethod::Preset(m));
        } else if let Some(id) = t.strip_prefix("saved:").and_then(|i| i.parse::<i64>().ok()) {
            let saved = state.store.method_for(me.id, id).await?;
            let spec = diaphane_renderer::SceneSpec::from_json(&saved.spec)
                .map_err(|e| invalid(format!("saved method {:?}: {e}", saved.name)))?;
            let own = OwnMethod::from_spec(&saved.name, &saved.description, &spec)
                .map_err(|e| invalid(format!("saved method {:?}: {e}", saved.name)))?;
            out.push(StudyMethod::Own(own));
        } else {
            return Err(invalid(format!("not a method choice: {:?}", crate::store::cut(t, 40))));
        }
    }
    Ok(out)
}

/// The OBJ files under the model root's `models/` folder, as recipe paths.
pub(super) fn available_models(state: &AppState) -> Vec<String> {
    let mut out: Vec<String> = std::fs::read_dir(state.models.root().join("models"))
        .map(|d| {
            d.flatten()
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.ends_with(".obj"))
                .map(|n| format!("models/{n}"))
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    out
}

pub async fn list(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let me = &a.session.experimenter;
    let models = available_models(&state);
    let recipe = serde_json::to_string_pretty(&serde_json::json!({
        "slug": "my-study",
        "title": "My transparency study",
        "models": models.iter().take(2).collect::<Vec<_>>(),
        "views": 1,
        "gauges": 4,
        "label_pairs": 4,
        "seed": 1,
        "size": [512, 512],
    }))
    .map_err(internal)?;
    html(StudiesPage {
        me,
        csrf: &a.session.csrf_token,
        studies: state.store.visible_studies(me).await?,
        recipe,
        models,
        methods: method_choices(&state, me).await?,
        problem: None,
    })
}

/// The scene every method's thumbnail shows: the same model and view, so that the
/// create form compares methods, not scenes. 192² pixels, shown at 96 CSS pixels (sharp
/// on a high-density screen); a thumbnail is no stimulus.
fn thumbnail_spec(state: &AppState, method: &diaphane_renderer::StudyMethod) -> Result<SceneSpec, HtmlError> {
    let models = available_models(state);
    let model = models
        .iter()
        .find(|m| m.as_str() == "models/bunny.obj")
        .or(models.first())
        .ok_or_else(|| HtmlError(ApiError::NotFound("the server has no models".into())))?;
    let base = SceneSpec::from_json(
        &serde_json::json!({"model": model, "size": [192, 192], "camera": {"yaw_deg": 30, "pitch_deg": 15}})
            .to_string(),
    )
    .map_err(internal)?;
    Ok(method.applied(&base))
}

async fn thumbnail(state: &Arc<AppState>, method: diaphane_renderer::StudyMethod) -> Result<Response, HtmlError> {
    let spec = thumbnail_spec(state, &method)?;
    png_of(state, spec, method.name()).await
}

/// A small picture for the dashboard (a thumbnail), rendered by the worker or taken
/// from its cache; `label` names what it shows in an error.
pub(super) async fn png_of(state: &Arc<AppState>, spec: SceneSpec, label: &str) -> Result<Response, HtmlError> {
    let models = state.models.clone();
    let resolved = spec.clone();
    let hash = tokio::task::spawn_blocking(move || Scene::resolve(resolved, &models).map(|s| s.content_hash))
        .await
        .map_err(internal)?
        .map_err(|e| invalid(format!("{label} cannot be shown: {e}")))?;
    let png = state.worker.get(&hash, &spec).await.map_err(ApiError::from)?;
    Ok(private_png(&png))
}

/// A PNG for the dashboard only: kept by the browser for an hour, by nobody else.
fn private_png(png: &[u8]) -> Response {
    let mut r = (StatusCode::OK, png.to_vec()).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("private, max-age=3600"));
    r
}

/// `GET /admin/methods/preset/{name}/thumbnail.png`: a preset on the thumbnail scene.
pub async fn preset_thumbnail(
    State(state): State<Arc<AppState>>,
    Path(name): Path<String>,
) -> Result<Response, HtmlError> {
    let m = Method::ALL
        .into_iter()
        .find(|m| m.name() == name)
        .ok_or_else(|| HtmlError(ApiError::NotFound("no such preset".into())))?;
    thumbnail(&state, diaphane_renderer::StudyMethod::Preset(m)).await
}

/// `GET /admin/studio/methods/{id}/thumbnail.png`: a saved method (one's own, or one
/// shared with a study one is on) on the thumbnail scene, as a study would apply it.
pub async fn saved_thumbnail(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
) -> Result<Response, HtmlError> {
    let id: i64 = id
        .parse()
        .map_err(|_| HtmlError(ApiError::NotFound("no such saved method".into())))?;
    let saved = state.store.method_for(a.session.experimenter.id, id).await?;
    let spec = SceneSpec::from_json(&saved.spec).map_err(invalid)?;
    let own = diaphane_renderer::OwnMethod::from_spec(&saved.name, &saved.description, &spec).map_err(invalid)?;
    thumbnail(&state, diaphane_renderer::StudyMethod::Own(own)).await
}

/// Imports a checked package as a draft owned by its creator, once verified
/// ([`super::uploads::create_verified`]: at most two at once, the rest queued).
async fn create(state: &Arc<AppState>, a: &Access, package: StudyPackage) -> PageResult {
    super::uploads::create_verified(state, a, package).await
}

/// `POST /admin/studies` (multipart): a `study.json` package file.
pub async fn upload(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    mut form: Multipart,
) -> PageResult {
    let mut text = None;
    while let Some(field) = form.next_field().await.map_err(|e| invalid(e.body_text()))? {
        if field.name() == Some("package") {
            let bytes = field.bytes().await.map_err(|e| invalid(e.body_text()))?;
            text = Some(String::from_utf8(Vec::from(bytes)).map_err(|_| invalid("the package is not UTF-8 text"))?);
        }
    }
    let text = text
        .filter(|t| !t.trim().is_empty())
        .ok_or_else(|| invalid("choose a study.json file"))?;
    let package = StudyPackage::from_json(&text).map_err(|e| invalid(format!("{e:#}")))?;
    create(&state, &a, package).await
}

/// `POST /admin/studies/generate` (`recipe`, and `method` once per ticked method):
/// runs the generator on a recipe; the package becomes a draft study whose overview and
/// previews are the generator's preview. The ticked methods are the study's, in the
/// form's order; a recipe that names methods itself is used as written only when none
/// is ticked.
pub async fn generate(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(fields): Form<Vec<(String, String)>>,
) -> PageResult {
    let text = fields
        .iter()
        .find(|(k, _)| k == "recipe")
        .map(|(_, v)| v.as_str())
        .unwrap_or("");
    let ticked: Vec<&str> = fields
        .iter()
        .filter(|(k, _)| k == "method")
        .map(|(_, v)| v.as_str())
        .collect();
    match package_of_recipe(&state, &a, text, &ticked).await {
        Ok(package) => create(&state, &a, package).await,
        Err(Refused::Server(e)) => Err(e),
        Err(Refused::Form(problem)) => {
            // The form again, as it was sent, with the problem at its field: nothing
            // written is lost (422: the recipe, not the server, is at fault).
            let me = &a.session.experimenter;
            let mut methods = method_choices(&state, me).await?;
            for m in &mut methods {
                m.ticked = ticked.contains(&m.value.as_str());
            }
            let page = StudiesPage {
                me,
                csrf: &a.session.csrf_token,
                studies: state.store.visible_studies(me).await?,
                recipe: text.to_string(),
                models: available_models(&state),
                methods,
                problem: Some(problem),
            };
            let body = page.render().map_err(internal)?;
            Ok((StatusCode::UNPROCESSABLE_ENTITY, axum::response::Html(body)).into_response())
        }
    }
}

/// Why a recipe made no package: the recipe's fault, said at its field, or the server's.
enum Refused {
    Form(FormProblem),
    Server(HtmlError),
}

impl From<FormProblem> for Refused {
    fn from(p: FormProblem) -> Refused {
        Refused::Form(p)
    }
}

/// The package a recipe (and the ticked methods) makes, or what is wrong, at its field.
async fn package_of_recipe(
    state: &Arc<AppState>,
    a: &Access,
    text: &str,
    ticked: &[&str],
) -> Result<StudyPackage, Refused> {
    let me = &a.session.experimenter;
    if text.trim().is_empty() {
        return Err(FormProblem::at("recipe", "the recipe is empty: write one, or start from the example").into());
    }
    let mut recipe =
        diaphane_generator::Recipe::from_json(text).map_err(|e| FormProblem::at("recipe", format!("{e:#}")))?;
    if !ticked.is_empty() {
        let written: serde_json::Value = serde_json::from_str(text).map_err(|e| FormProblem::at("recipe", e))?;
        if written.get("methods").is_some() {
            return Err(FormProblem::at(
                "methods",
                "the recipe lists \"methods\" and methods are ticked below it: choose them in one place",
            )
            .into());
        }
        recipe.methods = ticked_methods(state, me, ticked)
            .await
            .map_err(|e| FormProblem::at("methods", e.0.public_message()))?;
        diaphane_generator::package::check_methods(&recipe.methods).map_err(|e| FormProblem::at("methods", e))?;
    }
    // A slug that is taken: said before minutes of generating. A draft of the same slug
    // may be deleted (with its pilot runs) to generate it again.
    if let Ok(existing) = state.store.study(&recipe.slug).await {
        // Only someone who may see that study learns more than that it exists.
        let sees = me.is_admin || matches!(state.store.role(existing.id, me.id).await, Ok(Some(_)));
        let mut p = FormProblem::at(
            "slug",
            if sees {
                format!(
                    "a study with the slug {:?} exists ({}): choose another slug{}",
                    recipe.slug,
                    existing.status,
                    if existing.status == StudyStatus::Draft {
                        ", or delete that draft to generate it again"
                    } else {
                        ""
                    }
                )
            } else {
                format!("a study with the slug {:?} exists: choose another slug", recipe.slug)
            },
        );
        if existing.status == StudyStatus::Draft && a_owns(state, &existing, me).await {
            p.fix = Some((
                format!("/admin/studies/{}/delete", existing.slug),
                "Delete that draft (says what goes with it first)".into(),
            ));
        }
        return Err(p.into());
    }
    // Only the models the server lists: anything else (a file that exists but is no
    // model, a path that names nothing) gets the same answer, so the form tells nothing
    // about the server's files.
    let listed = available_models(state);
    let uploaded: Vec<String> = state
        .store
        .visible_models(me)
        .await
        .map(|v| {
            v.into_iter()
                .map(|m| format!("{}{}", diaphane_generator::UPLOAD_PREFIX, m.name))
                .collect()
        })
        .unwrap_or_default();
    let unknown_model = |m: &str| FormProblem {
        field: "models",
        message: format!(
            "unknown model: {:?} — choose one of the models below (a model you uploaded is \"upload:NAME\")",
            crate::store::cut(m, 100)
        ),
        offered: listed.iter().chain(uploaded.iter()).cloned().collect(),
        fix: None,
    };
    let mut uploads = std::collections::BTreeMap::new();
    for m in recipe.models.iter().chain(recipe.practice_model.iter()) {
        if let Some(name) = m.strip_prefix(diaphane_generator::UPLOAD_PREFIX) {
            let model = state
                .store
                .model_by_name(me, name)
                .await
                .map_err(|_| unknown_model(m))?;
            uploads.insert(m.clone(), model.file());
            continue;
        }
        if !listed.iter().any(|l| l == m) {
            return Err(unknown_model(m).into());
        }
    }
    let models = state.models.clone();
    // A generator that stopped (a panic) is the server's fault, not the recipe's.
    let made =
        tokio::task::spawn_blocking(move || diaphane_generator::generate_with_uploads(&recipe, &models, &uploads))
            .await
            .map_err(|e| Refused::Server(internal(e)))?;
    Ok(made.map_err(|e| FormProblem::at("recipe", format!("{e:#}")))?)
}

/// Whether `me` may delete the study (its owner, or an administrator).
async fn a_owns(state: &AppState, study: &crate::store::Study, me: &Experimenter) -> bool {
    me.is_admin || matches!(state.store.role(study.id, me.id).await, Ok(Some(Role::Owner)))
}

#[cfg(test)]
mod tests {
    use super::{human_duration, shown_utc};

    #[test]
    fn durations_read_at_their_edges() {
        assert_eq!(human_duration(0), "0 s");
        assert_eq!(human_duration(-5), "0 s", "a clock step back is not a negative time");
        assert_eq!(human_duration(59), "59 s");
        assert_eq!(human_duration(60), "1 min 00 s");
        assert_eq!(human_duration(3599), "59 min 59 s");
        assert_eq!(human_duration(3600), "1 h 00 min");
        assert_eq!(human_duration(90_061), "25 h 01 min");
        assert_eq!(shown_utc("2026-12-17T04:34:10Z"), "2026-12-17 04:34:10");
    }
}
