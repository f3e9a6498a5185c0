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

struct RowView {
    number: usize,
    order: String,
    cells: Vec<i64>,
}

struct PartView {
    name: &'static str,
    variables: &'static str,
    trials: usize,
    /// Attention checks among them (not counted, not analysed).
    checks: usize,
    practice: usize,
}

struct ParticipantView {
    id: i64,
    external_id: String,
    row: i64,
    method: String,
    activity: &'static str,
    age: String,
    gender: String,
    progress: String,
    last_seen: String,
    /// When they agreed to take part (UTC), and how long they have taken so far (to
    /// finishing, or to when they were last seen).
    started: String,
    duration: String,
    excluded: bool,
    exclusion_reason: String,
    pilot: bool,
    /// Withdrew keeping their answers: no Restore (their choice).
    withdrawn: bool,
}

/// An RFC 3339 UTC time as the monitor shows it: `2026-12-17 04:34:10`.
fn shown_utc(t: &str) -> String {
    t.replacen('T', " ", 1).trim_end_matches('Z').to_string()
}

/// A duration as a person reads it: `42 s`, `7 min 05 s`, `2 h 03 min`.
pub fn human_duration(secs: i64) -> String {
    let secs = secs.max(0);
    match secs {
        0..60 => format!("{secs} s"),
        60..3600 => format!("{} min {:02} s", secs / 60, secs % 60),
        _ => format!("{} h {:02} min", secs / 3600, secs / 60 % 60),
    }
}

#[derive(Template)]
#[template(path = "admin/study.html")]
struct OverviewPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    owner: bool,
    slug: &'a str,
    title: &'a str,
    status: &'a str,
    /// The settings form's values: the study's, or what was sent when saving failed.
    form: SettingsValues,
    /// Why saving the settings failed (`field`, `message`); the form keeps what was sent.
    settings_problem: Option<(&'static str, String)>,
    /// Why the members form was refused, with what it said.
    members_problem: Option<MembersProblem>,
    /// The newest problems participants' pages reported.
    problems: Vec<ProblemView>,
    /// When the page was made (UTC), for the monitor's "as of".
    now: String,
    models: Vec<String>,
    methods: Vec<String>,
    /// Each method's definition, as the package stores it.
    definitions: Vec<MethodView>,
    rows: Vec<RowView>,
    parts: Vec<PartView>,
    participants: Vec<ParticipantView>,
    counts: Vec<(&'static str, usize)>,
    members: Vec<(String, &'static str)>,
    can_delete: bool,
    /// The cells a pilot run may take: (`ROW-METHOD`, 1-based, and how it reads).
    pilot_cells: Vec<(String, String)>,
    pilots: usize,
    /// The expected duration the consent screen states, and where its medians come from.
    estimate: crate::consent::Estimate,
    /// The study's language: the consent sentence is quoted as participants read it.
    language: diaphane_i18n::Language,
    /// When retention erases (or erased) the identifiers, in words.
    retention: String,
    /// The study's tombstones (erased participants), newest first.
    tombstones: Vec<crate::store::Tombstone>,
}

/// A study's method as the overview shows it.
pub(super) struct MethodView {
    pub name: String,
    /// `preset`, or `own` (with the preset it started from).
    pub kind: String,
    pub description: String,
    /// The definition as JSON: a preset's name, or the own method's resolved fields.
    pub definition: String,
}

pub(super) fn method_view(m: &diaphane_renderer::StudyMethod) -> MethodView {
    use diaphane_renderer::StudyMethod;
    match m {
        StudyMethod::Preset(p) => MethodView {
            name: p.name().into(),
            kind: "preset (the thesis's)".into(),
            description: String::new(),
            definition: format!("{:?}", p.name()),
        },
        StudyMethod::Own(o) => {
            let mut fields = serde_json::to_value(o).unwrap_or_default();
            if let Some(f) = fields.as_object_mut() {
                f.remove("name");
                f.remove("description");
                f.remove("from");
            }
            MethodView {
                name: o.name.clone(),
                kind: match o.from {
                    Some(p) => format!("own, from {}", p.name()),
                    None => "own".into(),
                },
                description: o.description.clone(),
                definition: serde_json::to_string_pretty(&fields).unwrap_or_default(),
            }
        }
    }
}

/// A problem a participant's page reported, as the monitor lists it.
pub struct ProblemView {
    created_at: String,
    reference: String,
    kind: String,
    participant: String,
    trial_key: String,
    detail: String,
}

/// How many of a study's problem reports the monitor lists.
const PROBLEMS_SHOWN: i64 = 50;

/// The variables each part records (thesis fig. 5.5), as `trials.csv` names them.
fn part_variables(part: Part) -> &'static str {
    match part {
        Part::Shape => {
            "time_ms, angle_error_deg, tilt_error_deg, slant_error_deg, abs_tilt_error_deg, abs_slant_error_deg, model, method"
        }
        Part::Depth => "time_ms, depth_error, model, method",
        Part::Text => "time_ms, text_error, model, method",
    }
}

pub async fn overview(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    overview_page(&state, &a, None).await
}

/// The study's page; with `edited`, the settings form shows what was sent and why it
/// could not be saved.
async fn overview_page(
    state: &Arc<AppState>,
    a: &Access,
    edited: Option<(SettingsValues, (&'static str, String))>,
) -> PageResult {
    overview_page_with(state, a, edited, None).await
}

async fn overview_page_with(
    state: &Arc<AppState>,
    a: &Access,
    edited: Option<(SettingsValues, (&'static str, String))>,
    members_problem: Option<MembersProblem>,
) -> PageResult {
    let study = a.study()?;
    let p = &study.package;
    let models = test_models(p);
    let methods: Vec<String> = p.methods.iter().map(|m| m.name().to_string()).collect();
    let now = unix_now();
    let counts = state.store.cell_counts(&study.slug, now).await?;
    let squares = latin_rows(p).map_err(internal)?;
    let rows = squares
        .iter()
        .enumerate()
        .map(|(i, r)| RowView {
            number: i + 1,
            order: r
                .iter()
                .filter_map(|&k| models.get(k).map(String::as_str))
                .collect::<Vec<_>>()
                .join(" → "),
            cells: counts.get(i).cloned().unwrap_or_default(),
        })
        .collect();
    let first = plan(p, 0, 0).map_err(internal)?;
    let parts = [Part::Shape, Part::Depth, Part::Text]
        .into_iter()
        .map(|part| PartView {
            name: part.as_str(),
            variables: part_variables(part),
            trials: first
                .iter()
                .filter(|t| t.part == part && !t.practice && !t.attention_check)
                .count(),
            checks: first.iter().filter(|t| t.part == part && t.attention_check).count(),
            practice: first.iter().filter(|t| t.part == part && t.practice).count(),
        })
        .collect();
    let mut planned: HashMap<(i64, i64), usize> = HashMap::new();
    let mut participants = Vec::new();
    let list = state.store.participants_overview(study.id, now).await?;
    let mut counts_by_activity: Vec<(&'static str, usize)> =
        ["started", "in progress", "abandoned", "finished", "excluded", "pilot"]
            .into_iter()
            .map(|k| (k, 0))
            .collect();
    for r in list {
        let total = match planned.get(&(r.row, r.method)) {
            Some(n) => *n,
            None => {
                let n = plan(p, r.row as usize, r.method as usize).map(|v| v.len()).unwrap_or(0);
                planned.insert((r.row, r.method), n);
                n
            }
        };
        let counted_as = if r.pilot { "pilot" } else { r.activity };
        if let Some(c) = counts_by_activity.iter_mut().find(|(k, _)| *k == counted_as) {
            c.1 += 1;
        }
        participants.push(ParticipantView {
            id: r.id,
            external_id: r.external_id.unwrap_or_default(),
            row: r.row + 1,
            method: methods.get(r.method as usize).map_or("?", String::as_str).to_string(),
            activity: r.activity,
            age: r.age.map(|a| a.to_string()).unwrap_or_default(),
            gender: r.gender.unwrap_or_default(),
            progress: format!("{} / {total}", r.answered),
            last_seen: shown_utc(&rfc3339(r.last_seen)),
            started: shown_utc(&r.created_at),
            duration: parse_rfc3339(&r.created_at)
                .map(|from| {
                    let to = r.finished_at.as_deref().and_then(parse_rfc3339).unwrap_or(r.last_seen);
                    human_duration(to - from)
                })
                .unwrap_or_default(),
            excluded: r.state == ParticipantState::Excluded,
            exclusion_reason: r.exclusion_reason.unwrap_or_default(),
            pilot: r.pilot,
            withdrawn: r.withdrawn,
        });
    }
    let mut members: Vec<(String, &'static str)> = state
        .store
        .members(study.id)
        .await?
        .into_iter()
        .map(|(e, r)| (e.email, r.as_str()))
        .collect();
    // Administrators may do everything an owner may on every study: shown, so that no
    // study looks ownerless and nobody's access is a surprise.
    for e in state.store.experimenters().await? {
        if e.is_admin {
            match members.iter_mut().find(|(m, _)| *m == e.email) {
                Some(m) => m.1 = "administrator (and member)",
                None => members.push((e.email, "administrator (every study)")),
            }
        }
    }
    let pilot_cells = squares
        .iter()
        .enumerate()
        .flat_map(|(i, r)| {
            let order = r
                .iter()
                .filter_map(|&k| models.get(k).map(String::as_str))
                .collect::<Vec<_>>()
                .join(" → ");
            methods
                .iter()
                .enumerate()
                .map(move |(j, m)| (format!("{}-{}", i + 1, j + 1), format!("row {} ({order}) · {m}", i + 1)))
        })
        .collect();
    let pilots = participants.iter().filter(|p| p.pilot).count();
    let estimate = state.estimate(study).await?;
    html(OverviewPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        owner: a.is_owner(),
        slug: &study.slug,
        title: &study.title,
        status: study.status.as_str(),
        form: match &edited {
            Some((values, _)) => values.clone(),
            None => SettingsValues::of(study),
        },
        settings_problem: edited.map(|(_, problem)| problem),
        members_problem,
        problems: state
            .store
            .recent_problems(study.id, PROBLEMS_SHOWN)
            .await?
            .into_iter()
            .map(|x| ProblemView {
                created_at: shown_utc(&x.created_at),
                reference: x.reference,
                kind: x.kind,
                participant: x.participant_id.map(|id| id.to_string()).unwrap_or_default(),
                trial_key: x.trial_key,
                detail: x.detail,
            })
            .collect(),
        now: shown_utc(&rfc3339(now)),
        models,
        definitions: p.methods.iter().map(method_view).collect(),
        methods,
        rows,
        parts,
        can_delete: study.status == StudyStatus::Draft && participants.iter().all(|p| p.pilot),
        participants,
        pilot_cells,
        pilots,
        estimate,
        language: study.language(),
        retention: retention_words(study),
        tombstones: state.store.tombstones(study.id).await?,
        counts: counts_by_activity,
        members,
    })
}

/// What retention does for this study, in words: when it will erase the identifiers,
/// or when it did.
fn retention_words(study: &crate::store::Study) -> String {
    match (&study.identifiers_erased_at, study.retention_days, &study.closed_at) {
        (Some(at), _, _) => format!("identifiers were erased at {} UTC (retention)", shown_utc(at)),
        (None, None, _) => "none: identifiers are kept until erased by hand".into(),
        (None, Some(d), None) => format!("identifiers are erased {d} days after the study closes"),
        (None, Some(d), Some(closed)) => match crate::store::parse_rfc3339(closed) {
            Some(t) => format!(
                "identifiers are erased {d} days after the study closed, at {} UTC",
                shown_utc(&rfc3339(t + d * 86_400))
            ),
            None => format!("identifiers are erased {d} days after the study closes"),
        },
    }
}

/// The settings form's fields as the page shows them.
#[derive(Clone, Debug, Default)]
pub(super) struct SettingsValues {
    title: String,
    consent_text: String,
    completion_code: String,
    redirect_url: String,
    active_timeout_s: String,
    prolific_study_id: String,
    contact_text: String,
    min_screen: [String; 2],
    min_stimulus_px: String,
    joins_per_address: String,
    max_participants: String,
    resume_by_panel_id: bool,
    fullscreen: bool,
    /// Days after closing; empty: none.
    retention_days: String,
}

impl SettingsValues {
    fn of(study: &crate::store::Study) -> SettingsValues {
        SettingsValues {
            title: study.title.clone(),
            consent_text: study.consent_text.clone(),
            completion_code: study.completion_code.clone(),
            redirect_url: study.redirect_url.clone().unwrap_or_default(),
            active_timeout_s: study.active_timeout_s.to_string(),
            prolific_study_id: study.prolific_study_id.clone().unwrap_or_default(),
            contact_text: study.contact_text.clone(),
            min_screen: study.min_screen.map(|v| v.to_string()),
            min_stimulus_px: study.min_stimulus_px.to_string(),
            joins_per_address: study.joins_per_address.to_string(),
            max_participants: study.max_participants.map(|n| n.to_string()).unwrap_or_default(),
            resume_by_panel_id: study.resume_by_panel_id,
            fullscreen: study.fullscreen,
            retention_days: study.retention_days.map(|d| d.to_string()).unwrap_or_default(),
        }
    }

    /// What was sent, over the study's values for fields the form left out.
    fn sent(f: &SettingsForm, study: &crate::store::Study) -> SettingsValues {
        let mut v = SettingsValues::of(study);
        v.title = f.title.clone();
        v.consent_text = f.consent_text.clone();
        v.completion_code = f.completion_code.clone();
        v.redirect_url = f.redirect_url.clone();
        v.active_timeout_s = f.active_timeout_s.clone();
        v.prolific_study_id = f.prolific_study_id.clone();
        v.contact_text = f.contact_text.clone();
        if let Some(w) = &f.min_screen_width {
            v.min_screen[0] = w.clone();
        }
        if let Some(h) = &f.min_screen_height {
            v.min_screen[1] = h.clone();
        }
        if let Some(x) = &f.min_stimulus_px {
            v.min_stimulus_px = x.clone();
        }
        if let Some(x) = &f.joins_per_address {
            v.joins_per_address = x.clone();
        }
        if let Some(x) = &f.max_participants {
            v.max_participants = x.clone();
        }
        v.resume_by_panel_id = f.resume_by_panel_id.is_some();
        v.fullscreen = f.fullscreen.is_some();
        if let Some(x) = &f.retention_days {
            v.retention_days = x.clone();
        }
        v
    }
}

/// The settings field a refusal is about, from its words (each names its field).
fn settings_field(message: &str) -> &'static str {
    let m = message.to_lowercase();
    [
        ("completion code", "completion_code"),
        ("redirect", "redirect_url"),
        ("timeout", "active_timeout_s"),
        ("prolific", "prolific_study_id"),
        ("contact", "contact_text"),
        ("stimulus", "min_stimulus_px"),
        ("screen", "min_screen"),
        ("width", "min_screen"),
        ("height", "min_screen"),
        ("joins", "joins_per_address"),
        ("retention", "retention_days"),
        ("cap", "max_participants"),
        ("participants", "max_participants"),
        ("consent", "consent_text"),
        ("title", "title"),
    ]
    .into_iter()
    .find(|(word, _)| m.contains(word))
    .map_or("settings", |(_, field)| field)
}

#[derive(Deserialize)]
pub struct SettingsForm {
    title: String,
    consent_text: String,
    completion_code: String,
    redirect_url: String,
    active_timeout_s: String,
    /// Empty: Prolific's ids are not required.
    #[serde(default)]
    prolific_study_id: String,
    #[serde(default)]
    contact_text: String,
    /// Absent: unchanged.
    #[serde(default)]
    min_screen_width: Option<String>,
    #[serde(default)]
    min_screen_height: Option<String>,
    #[serde(default)]
    min_stimulus_px: Option<String>,
    #[serde(default)]
    joins_per_address: Option<String>,
    /// Empty: no cap.
    #[serde(default)]
    max_participants: Option<String>,
    /// The checkbox: present when ticked.
    #[serde(default)]
    fullscreen: Option<String>,
    /// The checkbox: present when ticked.
    #[serde(default)]
    resume_by_panel_id: Option<String>,
    /// Days after closing at which identifiers are erased; empty: none.
    #[serde(default)]
    retention_days: Option<String>,
}

/// A whole number from a form field.
fn whole(name: &str, v: &str) -> Result<i64, HtmlError> {
    v.trim()
        .parse()
        .map_err(|_| invalid(format!("the {name} must be a whole number, got {v:?}")))
}

/// A whole number from a form field where empty means none (no cap, no retention).
fn whole_or_none(name: &str, v: &str) -> Result<Option<i64>, HtmlError> {
    let v = v.trim();
    if v.is_empty() {
        Ok(None)
    } else {
        whole(name, v).map(Some)
    }
}

/// A whole number of pixels from a form field.
fn pixels(name: &str, v: &str) -> Result<i64, HtmlError> {
    v.trim()
        .parse()
        .map_err(|_| invalid(format!("the minimum screen {name} must be whole pixels, got {v:?}")))
}

pub async fn settings(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<SettingsForm>,
) -> PageResult {
    let study = a.study()?;
    match save_settings(&state, study, &f).await {
        Ok(()) => Ok(see_other(&format!("/admin/studies/{}", study.slug))),
        // A refusal the experimenter can fix: the page again, as it was sent, with the
        // problem at its field (422). Anything else is the server's (a plain error page).
        Err(HtmlError(ApiError::Invalid(message))) => {
            let field = settings_field(&message);
            let values = SettingsValues::sent(&f, study);
            let page = overview_page(&state, &a, Some((values, (field, message)))).await?;
            let mut r = page.into_response();
            *r.status_mut() = StatusCode::UNPROCESSABLE_ENTITY;
            Ok(r)
        }
        Err(e) => Err(e),
    }
}

async fn save_settings(state: &AppState, study: &crate::store::Study, f: &SettingsForm) -> Result<(), HtmlError> {
    let timeout: i64 = f.active_timeout_s.trim().parse().map_err(|_| {
        invalid(format!(
            "the active timeout must be whole seconds, got {:?}",
            f.active_timeout_s
        ))
    })?;
    let redirect = f.redirect_url.trim();
    let min_screen = match (&f.min_screen_width, &f.min_screen_height) {
        (Some(w), Some(h)) => Some([pixels("width", w)?, pixels("height", h)?]),
        _ => None,
    };
    state
        .store
        .update_settings(
            &study.slug,
            &StudySettings {
                title: Some(f.title.trim().to_string()),
                consent_text: Some(f.consent_text.trim().to_string()),
                completion_code: Some(f.completion_code.trim().to_string()),
                redirect_url: Some((!redirect.is_empty()).then(|| redirect.to_string())),
                active_timeout_s: Some(timeout),
                prolific_study_id: Some(Some(f.prolific_study_id.trim().to_string()).filter(|id| !id.is_empty())),
                contact_text: Some(f.contact_text.trim().to_string()),
                min_screen,
                min_stimulus_px: f
                    .min_stimulus_px
                    .as_deref()
                    .map(|v| pixels("stimulus size", v))
                    .transpose()?,
                fullscreen: Some(f.fullscreen.is_some()),
                resume_by_panel_id: Some(f.resume_by_panel_id.is_some()),
                joins_per_address: f
                    .joins_per_address
                    .as_deref()
                    .map(|v| whole("joins per address", v))
                    .transpose()?,
                max_participants: f
                    .max_participants
                    .as_deref()
                    .map(|v| whole_or_none("participant cap", v))
                    .transpose()?,
                retention_days: f
                    .retention_days
                    .as_deref()
                    .map(|v| whole_or_none("retention days", v))
                    .transpose()?,
                ..StudySettings::default()
            },
        )
        .await?;
    Ok(())
}

#[derive(Deserialize)]
pub struct StatusForm {
    status: String,
}

pub async fn status(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<StatusForm>,
) -> PageResult {
    let study = a.study()?;
    let status = match StudyStatus::parse(&f.status) {
        Some(s @ (StudyStatus::Open | StudyStatus::Closed)) => s,
        _ => return Err(invalid(format!("a study is opened or closed, not {:?}", f.status))),
    };
    // The status is checked above and the study exists (the guard found it): what can
    // still fail is the database.
    state.store.set_status(&study.slug, status).await?;
    tracing::info!(study = %study.slug, status = %f.status, "study status");
    Ok(see_other(&format!("/admin/studies/{}", study.slug)))
}

/// A question before an action that cannot be taken back lightly: a page with the
/// facts and one POST button, so that it works without JavaScript.
#[derive(Template)]
#[template(path = "admin/confirm.html")]
struct ConfirmPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    heading: String,
    lines: Vec<String>,
    action: String,
    fields: Vec<(&'static str, String)>,
    button: String,
    button_class: &'static str,
    back: String,
}

/// Who is in a study now, by what the monitor shows, pilots apart.
struct Attendance {
    taking_part: usize,
    finished: usize,
    pilots: usize,
}

async fn attendance(state: &AppState, study_id: i64) -> Result<Attendance, HtmlError> {
    let list = state.store.participants_overview(study_id, unix_now()).await?;
    let real = || list.iter().filter(|r| !r.pilot);
    Ok(Attendance {
        taking_part: real()
            .filter(|r| matches!(r.activity, "started" | "in progress"))
            .count(),
        finished: real().filter(|r| r.activity == "finished").count(),
        pilots: list.iter().filter(|r| r.pilot).count(),
    })
}

fn people(n: usize) -> String {
    match n {
        1 => "1 participant".into(),
        n => format!("{n} participants"),
    }
}

#[derive(Deserialize)]
pub struct ConfirmStatusQuery {
    to: String,
}

/// `GET /admin/studies/{slug}/status?to=open|closed`: what opening or closing means
/// now, and the button that does it.
pub async fn confirm_status(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    axum::extract::Query(q): axum::extract::Query<ConfirmStatusQuery>,
) -> PageResult {
    let study = a.study()?;
    let to = match StudyStatus::parse(&q.to) {
        Some(s @ (StudyStatus::Open | StudyStatus::Closed)) => s,
        _ => return Err(invalid(format!("a study is opened or closed, not {:?}", q.to))),
    };
    let now = attendance(&state, study.id).await?;
    let mut lines = Vec::new();
    let (heading, button) = match to {
        StudyStatus::Open => {
            lines.push(format!(
                "Anyone with the link /s/{} can then join, and is assigned a Latin-square cell. {} finished before; {} taking part now.",
                study.slug,
                people(now.finished),
                match now.taking_part {
                    0 => "nobody is".to_string(),
                    1 => "1 is".into(),
                    n => format!("{n} are"),
                }
            ));
            if now.pilots > 0 {
                lines.push(format!(
                    "The study has {} pilot {}: they stay out of the statistics and the default exports, and can be deleted from the study's page.",
                    now.pilots,
                    if now.pilots == 1 { "run" } else { "runs" }
                ));
            }
            (
                format!("Open “{}” for participants?", study.title),
                "Open for participants",
            )
        }
        _ => {
            lines.push(format!(
                "{} taking part right now: they can finish, and their answers are stored; nobody new can join. {} finished.",
                match now.taking_part {
                    0 => "Nobody is".to_string(),
                    1 => "1 participant is".into(),
                    n => format!("{n} participants are"),
                },
                people(now.finished)
            ));
            lines.push("A closed study can be opened again.".into());
            (format!("Close “{}”?", study.title), "Close the study")
        }
    };
    html(ConfirmPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        heading,
        lines,
        action: format!("/admin/studies/{}/status", study.slug),
        fields: vec![("status", to.as_str().to_string())],
        button: button.into(),
        button_class: if to == StudyStatus::Open { "primary" } else { "danger" },
        back: format!("/admin/studies/{}", study.slug),
    })
}

/// `GET /admin/studies/{slug}/delete`: what deleting the draft takes with it (its pilot
/// runs), before the button that does it. To generate a draft again, it is deleted and
/// its recipe generated anew.
pub async fn confirm_delete(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    let now = attendance(&state, study.id).await?;
    let mut lines = vec![format!(
        "The draft, its scenes and its settings are deleted; its slug {:?} is free again for a new draft (generate the recipe again to regenerate it).",
        study.slug
    )];
    lines.push(match now.pilots {
        0 => "It has no pilot runs.".to_string(),
        1 => "Its 1 pilot run is deleted with it, with every answer it recorded.".into(),
        n => format!("Its {n} pilot runs are deleted with it, with every answer they recorded."),
    });
    html(ConfirmPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        heading: format!("Delete the draft “{}”?", study.title),
        lines,
        action: format!("/admin/studies/{}/delete", study.slug),
        fields: vec![],
        button: "Delete this draft".into(),
        button_class: "danger",
        back: format!("/admin/studies/{}", study.slug),
    })
}

pub async fn delete(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    state.store.delete_draft(study.id).await?;
    Ok(see_other("/admin"))
}

#[derive(Deserialize)]
pub struct MemberForm {
    email: String,
    /// `owner`, `member` or `remove`.
    role: String,
}

pub async fn members(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<MemberForm>,
) -> PageResult {
    let study = a.study()?;
    match set_member(&state, study, &f).await {
        Ok(()) => Ok(see_other(&format!("/admin/studies/{}", study.slug))),
        // The page again with the address kept and the reason beside the form, in the
        // status the refusal has (404: no such account, 409: the last owner, 422).
        Err(HtmlError(e @ (ApiError::Invalid(_) | ApiError::NotFound(_) | ApiError::Conflict(_)))) => {
            let status = e.status();
            let page = overview_page_with(
                &state,
                &a,
                None,
                Some(MembersProblem {
                    email: f.email.clone(),
                    role: f.role.clone(),
                    message: e.public_message(),
                }),
            )
            .await?;
            let mut r = page.into_response();
            *r.status_mut() = status;
            Ok(r)
        }
        Err(e) => Err(e),
    }
}

/// The members form as it was sent, and why it was refused.
pub(super) struct MembersProblem {
    email: String,
    role: String,
    message: String,
}

async fn set_member(state: &AppState, study: &crate::store::Study, f: &MemberForm) -> Result<(), HtmlError> {
    let role = match f.role.as_str() {
        "remove" => None,
        r => Some(Role::parse(r).ok_or_else(|| invalid(format!("a role is owner or member, not {r:?}")))?),
    };
    let who = state
        .store
        .experimenter_by_email(&f.email)
        .await?
        .ok_or_else(|| HtmlError(StoreError::NotFound(format!("no account for {:?}", f.email.trim())).into()))?;
    state.store.set_role(study.id, who.id, role).await?;
    Ok(())
}

#[derive(Deserialize)]
pub struct ExclusionForm {
    /// `1` excludes, `0` restores.
    excluded: String,
    /// Why (required to exclude; stored, shown in the monitor and exported).
    #[serde(default)]
    reason: String,
}

pub async fn exclusion(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, id)): Path<(String, i64)>,
    Form(f): Form<ExclusionForm>,
) -> PageResult {
    let study = a.study()?;
    // The participant must be this study's: an owner of one study cannot touch another's.
    if state.store.participant_study(id).await? != study.id {
        return Err(StoreError::NotFound(format!("no participant {id} in this study")).into());
    }
    let reason = match f.excluded.as_str() {
        "1" => Some(f.reason.as_str()),
        "0" => None,
        v => return Err(invalid(format!("excluded is 1 or 0, not {v:?}"))),
    };
    state.store.set_excluded(id, reason).await?;
    tracing::info!(study = %study.slug, participant = id, reason, "exclusion");
    Ok(see_other(&format!("/admin/studies/{}#participants", study.slug)))
}

struct PreviewView {
    model: String,
    scene: String,
    methods: Vec<(usize, String)>,
}

#[derive(Template)]
#[template(path = "admin/previews.html")]
struct PreviewsPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    slug: &'a str,
    title: &'a str,
    previews: Vec<PreviewView>,
}

/// One shape scene and one depth scene per model, in every method.
pub async fn previews(Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    let p = &study.package;
    let methods: Vec<(usize, String)> = p.methods.iter().map(|m| m.name().to_string()).enumerate().collect();
    let mut previews = Vec::new();
    for model in p.models.iter().map(|m| &m.name) {
        for task in [Task::Shape, Task::Depth, Task::Text] {
            if let Some(s) = p.scenes.iter().find(|s| &s.model_name == model && s.task == task) {
                previews.push(PreviewView {
                    model: format!("{model}{}", if s.practice { " (practice)" } else { "" }),
                    scene: s.id.clone(),
                    methods: methods.clone(),
                });
            }
        }
    }
    html(PreviewsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &study.slug,
        title: &study.title,
        previews,
    })
}

/// The stimulus of a scene of the study in one method: its spec and content hash (the
/// spec recorded for `/stimuli/{hash}.png` too).
async fn preview_spec(
    state: &Arc<AppState>,
    a: &Access,
    scene: &str,
    method: usize,
) -> Result<(String, diaphane_renderer::SceneSpec, String), HtmlError> {
    let study = a.study()?;
    let p = &study.package;
    let s = p
        .scenes
        .iter()
        .find(|s| s.id == scene)
        .ok_or_else(|| HtmlError(ApiError::NotFound(format!("no scene {scene:?} in this study"))))?;
    let m = p
        .methods
        .get(method)
        .ok_or_else(|| HtmlError(ApiError::NotFound(format!("no method {method} in this study"))))?;
    let spec = m.applied(&s.spec);
    let models = state.models.clone();
    let resolved = spec.clone();
    let name = scene.to_string();
    let hash = tokio::task::spawn_blocking(move || Scene::resolve(resolved, &models).map(|s| s.content_hash))
        .await
        .map_err(internal)?
        .map_err(|e| internal(format!("scene {name}: {e}")))?;
    state.store.remember_stimulus(&hash, &spec).await?;
    Ok((hash, spec, m.name().to_string()))
}

/// A scene of the study in one method, rendered (or taken from the cache) now.
pub async fn preview_image(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, scene, method)): Path<(String, String, usize)>,
) -> Result<Response, HtmlError> {
    let (hash, spec, _) = preview_spec(&state, &a, &scene, method).await?;
    let png = state.worker.get(&hash, &spec).await.map_err(ApiError::from)?;
    Ok(private_png(&png))
}

struct BudgetRow {
    budget: u32,
    time_ms: String,
    mean_error: String,
    max_error: String,
    psnr: String,
    off_pct: String,
}

#[derive(Template)]
#[template(path = "admin/budgets.html")]
struct BudgetsPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    slug: &'a str,
    scene: &'a str,
    method: &'a str,
    depth: u32,
    exact_ms: String,
    smallest: u32,
    smallest_ms: String,
    relative: String,
    timing: &'static str,
    strategy: &'a str,
    rows: Vec<BudgetRow>,
    chart: String,
}

/// What layer budgets cost in accuracy and save in time for one stimulus of the study
/// (the accuracy/time report of `diaphane bench accuracy`, measured by the server's own
/// renderer once per stimulus).
pub async fn preview_budgets(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, scene, method)): Path<(String, String, usize)>,
) -> PageResult {
    let (hash, spec, method_name) = preview_spec(&state, &a, &scene, method).await?;
    let measured = state.worker.measure(&hash, &spec).await.map_err(ApiError::from)?;
    let (cases, summary) = measured.as_ref();
    let rows = cases
        .iter()
        .map(|c| BudgetRow {
            budget: c.budget,
            time_ms: format!("{:.2}", c.time_ms),
            mean_error: format!("{:.3}", c.error.mean_abs * 255.0),
            max_error: format!("{:.0}", c.error.max_abs * 255.0),
            psnr: c.error.psnr_db.map(|p| format!("{p:.1}")).unwrap_or_else(|| "∞".into()),
            off_pct: format!("{:.2}", c.error.pixels_off_pct),
        })
        .collect();
    let mut named = cases.clone();
    for c in &mut named {
        c.scene = scene.clone();
    }
    html(BudgetsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &a.study()?.slug,
        scene: &scene,
        method: &method_name,
        depth: summary.depth_complexity,
        exact_ms: format!("{:.2}", summary.exact_ms),
        smallest: summary.smallest_budget,
        smallest_ms: format!("{:.2}", summary.smallest_budget_ms),
        relative: format!("{:.0}", 100.0 * summary.relative_cost),
        timing: summary.timing,
        strategy: &summary.strategy,
        rows,
        chart: diaphane_study::plot::budget_chart(&named, &summary.method),
    })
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
