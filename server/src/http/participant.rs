//! The participant's routes: the study link, the JSON API the page drives, stimuli and
//! the page's static files. The browser reports what the participant did; the server
//! scores it from ground truth.

use std::sync::Arc;

use askama::Template;
use axum::Json;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use diaphane_study::Part;
use diaphane_study::scoring::{self, TrialResponse};
use serde::{Deserialize, Serialize};

use super::{ApiError, AppState, Planned, cookie};
use crate::store::{
    Join, NewTrial, Participant, ParticipantState, Study, check_idempotency_key, check_time_ms, unix_now,
};

type ApiResult<T> = Result<T, ApiError>;

pub async fn healthz(State(state): State<Arc<AppState>>) -> ApiResult<&'static str> {
    state
        .store
        .list()
        .await
        .map_err(|e| ApiError::Internal(format!("database: {e:#}")))?;
    Ok("ok")
}

/// Query parameters of a study link (Prolific's, or a plain `pid`).
#[derive(Debug, Default, Deserialize)]
pub struct LinkParams {
    #[serde(rename = "PROLIFIC_PID")]
    prolific_pid: Option<String>,
    #[serde(rename = "STUDY_ID")]
    study_id: Option<String>,
    #[serde(rename = "SESSION_ID")]
    session_id: Option<String>,
    pid: Option<String>,
}

#[derive(Template)]
#[template(path = "participant.html")]
struct ParticipantPage<'a> {
    title: &'a str,
    token: &'a str,
}

#[derive(Template)]
#[template(path = "message.html")]
struct MessagePage<'a> {
    title: &'a str,
    message: &'a str,
}

fn cookie_name(slug: &str) -> String {
    format!("diaphane_{}", slug.replace('-', "_"))
}

fn message(status: StatusCode, title: &str, text: &str) -> Response {
    let page = MessagePage { title, message: text }
        .render()
        .unwrap_or_else(|_| text.to_string());
    (status, Html(page)).into_response()
}

/// Whether a path belongs to the JSON side (the page's API and the stimuli), whose
/// errors are JSON like every other answer there.
fn is_api(uri: &axum::http::Uri) -> bool {
    uri.path().starts_with("/api/") || uri.path().starts_with("/stimuli/")
}

/// No route has this path: JSON under `/api/` and `/stimuli/`, a page elsewhere.
pub async fn not_found(uri: axum::http::Uri) -> Response {
    if is_api(&uri) {
        ApiError::NotFound(format!("no API route {}", uri.path())).into_response()
    } else {
        message(StatusCode::NOT_FOUND, "Not found", "There is nothing at this address.")
    }
}

/// The path exists, the method does not: 405, in the same two forms.
pub async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> Response {
    if is_api(&uri) {
        ApiError::MethodNotAllowed(format!("{} does not take {method}", uri.path())).into_response()
    } else {
        message(
            StatusCode::METHOD_NOT_ALLOWED,
            "Not allowed",
            "This address does not take that kind of request.",
        )
    }
}

/// `/s/{slug}`: joins (or resumes, by cookie or external id) and serves the page.
pub async fn start(
    State(state): State<Arc<AppState>>,
    Path(slug): Path<String>,
    Query(q): Query<LinkParams>,
    headers: HeaderMap,
) -> Response {
    let name = cookie_name(&slug);
    let study = match state.store.study(&slug).await {
        Ok(s) => s,
        Err(_) => {
            return message(
                StatusCode::NOT_FOUND,
                "Study not found",
                "There is no study at this address.",
            );
        }
    };
    // A participant who has this study's cookie resumes (or is told they are done). An
    // unknown token joins afresh; any other failure must not start a second session.
    let known = match cookie(&headers, &name) {
        Some(token) => match state.store.participant(&token, unix_now()).await {
            Ok(p) => Some(p),
            Err(crate::store::StoreError::NotFound(_)) => None,
            Err(e) => return ApiError::from(e).into_response(),
        },
        None => None,
    };
    if let Some(p) = known
        && p.study_id == study.id
    {
        return match p.state {
            ParticipantState::Started => page(&study, &p.token, &name, super::secure_cookies(&state, &headers)),
            _ => message(
                StatusCode::GONE,
                "Thank you",
                "You have already taken part in this study; it can be taken only once.",
            ),
        };
    }
    let who = Join {
        // A study that requires Prolific's link takes its participant id only from
        // PROLIFIC_PID (a plain `pid` would let the requirement be met by hand).
        external_id: if study.prolific_study_id.is_some() {
            q.prolific_pid
        } else {
            q.prolific_pid.or(q.pid)
        },
        external_study: q.study_id,
        external_session: q.session_id,
        now: unix_now(),
    };
    match state.store.join(&slug, &who).await {
        Ok(joined) => page(
            &study,
            &joined.participant().token,
            &name,
            super::secure_cookies(&state, &headers),
        ),
        Err(e) => match ApiError::from(e) {
            ApiError::Gone(m) => message(StatusCode::GONE, "Thank you", &m),
            ApiError::NotFound(m) => message(StatusCode::NOT_FOUND, "Study not available", &m),
            ApiError::Invalid(m) => message(StatusCode::UNPROCESSABLE_ENTITY, "Invalid link", &m),
            ApiError::Conflict(m) => message(StatusCode::CONFLICT, "Already in progress", &m),
            other => other.into_response(),
        },
    }
}

fn page(study: &Study, token: &str, cookie_name: &str, secure: bool) -> Response {
    let html = match (ParticipantPage {
        title: &study.title,
        token,
    })
    .render()
    {
        Ok(h) => h,
        Err(e) => return ApiError::Internal(format!("template: {e}")).into_response(),
    };
    let mut r = Html(html).into_response();
    let c = format!(
        "{cookie_name}={token}; Path=/; Max-Age=2592000; HttpOnly; SameSite=Lax{}",
        if secure { "; Secure" } else { "" }
    );
    if let Ok(v) = HeaderValue::from_str(&c) {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// The participant of a token, with their study.
async fn who(state: &AppState, token: &str) -> ApiResult<(Participant, Study)> {
    if token.len() != 32 || !token.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(ApiError::NotFound("unknown participant".into()));
    }
    Ok(state.store.participant_and_study(token, unix_now()).await?)
}

/// The plan of the participant's cell, computed once per cell (resolving every
/// stimulus for its content hash loads models and lays out labels: CPU work, off the
/// async threads), with every stimulus's spec recorded for `/stimuli/{hash}.png`.
async fn plan_of(state: &Arc<AppState>, p: &Participant, study: &Study) -> ApiResult<Arc<Vec<Planned>>> {
    plan_of_cell(state, study.id, &study.package, p.row, p.method).await
}

async fn plan_of_cell(
    state: &Arc<AppState>,
    study_id: i64,
    package: &Arc<diaphane_generator::StudyPackage>,
    row: i64,
    method: i64,
) -> ApiResult<Arc<Vec<Planned>>> {
    let key = (study_id, row, method);
    if let Some(plan) = state.plans.lock().expect("plans poisoned").get(&key) {
        return Ok(plan.clone());
    }
    let package = package.clone();
    let models = state.models.clone();
    let (row, method) = (row as usize, method as usize);
    let planned = tokio::task::spawn_blocking(move || diaphane_study::plan::stimuli(&package, row, method, &models))
        .await
        .map_err(|e| ApiError::Internal(e.to_string()))?
        .map_err(|e| ApiError::Internal(e.to_string()))?;
    let mut seen = std::collections::BTreeSet::new();
    for t in &planned {
        if seen.insert(t.hash.clone()) {
            state.store.remember_stimulus(&t.hash, &t.trial.spec).await?;
        }
    }
    let planned = Arc::new(planned);
    state.plans.lock().expect("plans poisoned").insert(key, planned.clone());
    Ok(planned)
}

#[derive(Serialize)]
pub struct TrialView {
    key: String,
    part: Part,
    practice: bool,
    stimulus: String,
    size: [u32; 2],
    gauge: Option<[u32; 2]>,
    /// Depth trials: the left and the right label's texts, for the answer buttons.
    labels: Option<[String; 2]>,
}

#[derive(Serialize)]
pub struct ProgressView {
    study: StudyView,
    state: &'static str,
    consented: bool,
    registered: bool,
    trials: Vec<TrialView>,
    answered: Vec<String>,
    done: Option<DoneView>,
}

#[derive(Serialize)]
pub struct StudyView {
    slug: String,
    title: String,
    consent: String,
}

#[derive(Serialize)]
pub struct DoneView {
    completion_code: String,
    redirect_url: Option<String>,
}

/// Everything the page needs to run (or resume) the participant's session; no answers.
pub async fn progress(State(state): State<Arc<AppState>>, Path(token): Path<String>) -> ApiResult<Json<ProgressView>> {
    let (p, study) = who(&state, &token).await?;
    let planned = plan_of(&state, &p, &study).await?;
    let answered = state.store.answered(p.id).await?;
    Ok(Json(ProgressView {
        study: StudyView {
            slug: study.slug.clone(),
            title: study.title.clone(),
            consent: study.consent_text.clone(),
        },
        state: p.state.as_str(),
        consented: p.consented,
        registered: p.registered(),
        trials: planned
            .iter()
            .map(|t| TrialView {
                key: t.trial.key.clone(),
                part: t.trial.part,
                practice: t.trial.practice,
                stimulus: format!("/stimuli/{}.png", t.hash),
                size: t.trial.size,
                gauge: t.trial.gauge,
                labels: t.trial.labels.clone(),
            })
            .collect(),
        answered,
        done: (p.state == ParticipantState::Finished).then(|| done_view(&study)),
    }))
}

fn done_view(study: &Study) -> DoneView {
    DoneView {
        completion_code: study.completion_code.clone(),
        redirect_url: study.redirect_url.clone(),
    }
}

fn started(p: &Participant) -> ApiResult<()> {
    match p.state {
        ParticipantState::Started => Ok(()),
        _ => Err(ApiError::Gone("this participation has ended".into())),
    }
}

pub async fn consent(State(state): State<Arc<AppState>>, Path(token): Path<String>) -> ApiResult<StatusCode> {
    let (p, _) = who(&state, &token).await?;
    started(&p)?;
    state.store.consent(p.id).await?;
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Registration {
    age: i64,
    gender: String,
}

pub async fn register(
    State(state): State<Arc<AppState>>,
    Path(token): Path<String>,
    body: Result<Json<Registration>, axum::extract::rejection::JsonRejection>,
) -> ApiResult<StatusCode> {
    let Json(r) = body?;
    let (p, _) = who(&state, &token).await?;
    started(&p)?;
    if !p.consented {
        return Err(ApiError::Conflict("consent comes before registration".into()));
    }
    super::text::check_text("gender", &r.gender)?;
    state.store.register(p.id, r.age, &r.gender).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// What the participant did in one trial, as the page posts it.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrialPost {
    idempotency_key: String,
    trial_key: String,
    /// From the stimulus being painted to the answer, measured in the browser.
    time_ms: f64,
    response: TrialResponse,
}

impl TrialPost {
    /// What a post must be, whoever sent it: the store's own rules for the key and the
    /// time (the same ones its inserts check).
    fn validate(&self) -> ApiResult<()> {
        super::text::check_text("the idempotency key", &self.idempotency_key)?;
        super::text::check_text("the trial key", &self.trial_key)?;
        if let Some(text) = &self.response.text {
            super::text::check_text("the typed answer", text)?;
        }
        check_idempotency_key(&self.idempotency_key)?;
        check_time_ms(self.time_ms)?;
        Ok(())
    }
}

#[derive(Serialize)]
pub struct TrialAck {
    trial_key: String,
    /// False when this post repeated one already stored.
    stored: bool,
}

pub async fn post_trial(
    State(state): State<Arc<AppState>>,
    Path(token): Path<String>,
    body: Result<Json<TrialPost>, axum::extract::rejection::JsonRejection>,
) -> ApiResult<Json<TrialAck>> {
    let Json(t) = body?;
    // The hot path: the participant's identity and package from memory, the plan of
    // their cell from memory, one statement to store the trial. Whether they may post is
    // checked by that statement; when it stores nothing, the slow path says why.
    if token.len() != 32 || !token.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(ApiError::NotFound("unknown participant".into()));
    }
    let now = unix_now();
    let me = state.store.identity(&token, now).await?;
    let package = state.store.package_of(me.study_id).await?;
    t.validate()?;
    let planned = plan_of_cell(&state, me.study_id, &package, me.row, me.method).await?;
    let Some(pt) = planned.iter().find(|x| x.trial.key == t.trial_key) else {
        return Err(ApiError::Invalid(format!(
            "{:?} is not one of your trials",
            t.trial_key
        )));
    };
    let scores = scoring::score(&pt.trial.answer, &t.response).map_err(|e| ApiError::Invalid(e.to_string()))?;
    let new = NewTrial {
        idempotency_key: t.idempotency_key.clone(),
        trial_key: t.trial_key.clone(),
        part: pt.trial.part.as_str().into(),
        scene_id: pt.trial.scene_id.clone(),
        model: pt.trial.model.clone(),
        method: package
            .methods
            .get(me.method as usize)
            .map(|m| m.name().to_string())
            .unwrap_or_default(),
        practice: pt.trial.practice,
        response: serde_json::to_string(&t.response).map_err(|e| ApiError::Internal(e.to_string()))?,
        time_ms: t.time_ms,
        scores,
        stimulus_hash: pt.hash.clone(),
        renderer_version: diaphane_renderer::VERSION.into(),
    };
    if state.store.insert_trial_if_registered(me.id, &new).await?.is_some() {
        return Ok(Json(TrialAck {
            trial_key: new.trial_key,
            stored: true,
        }));
    }
    // Nothing stored: the participant may not post (yet, or any more), or this trial
    // was stored before.
    let p = state.store.participant(&token, now).await?;
    p.may_post()?;
    let stored = state.store.record_trial(p.id, &new).await?;
    Ok(Json(TrialAck {
        trial_key: stored.trial_key,
        stored: stored.created,
    }))
}

/// Ends the session once every trial is answered; returns the completion code (or
/// the study's redirect).
pub async fn finish(State(state): State<Arc<AppState>>, Path(token): Path<String>) -> ApiResult<Json<DoneView>> {
    let (p, study) = who(&state, &token).await?;
    if p.state == ParticipantState::Finished {
        return Ok(Json(done_view(&study)));
    }
    p.may_post()?;
    let planned = plan_of(&state, &p, &study).await?;
    let answered: std::collections::BTreeSet<String> = state.store.answered(p.id).await?.into_iter().collect();
    let missing = planned.iter().filter(|t| !answered.contains(&t.trial.key)).count();
    if missing > 0 {
        return Err(ApiError::Conflict(format!("{missing} trials are not answered yet")));
    }
    state.store.finish(p.id).await?;
    Ok(Json(done_view(&study)))
}

/// `/stimuli/{hash}.png`: from the disk cache, or rendered by the worker.
pub async fn stimulus(State(state): State<Arc<AppState>>, Path(file): Path<String>) -> ApiResult<Response> {
    let Some(hash) = file.strip_suffix(".png") else {
        return Err(ApiError::NotFound("stimuli are PNG files".into()));
    };
    if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(ApiError::NotFound("no such stimulus".into()));
    }
    // Cached: straight from memory (or the disk cache), no database, no copy.
    let png = match state.worker.cached(hash).await {
        Some(png) => png,
        None => {
            let spec = state.store.stimulus_spec(hash).await?;
            axum::body::Bytes::from(state.worker.get(hash, &spec).await?.as_ref().clone())
        }
    };
    let mut r = (StatusCode::OK, png).into_response();
    let h = r.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static("image/png"));
    // The hash names the content: it never changes.
    h.insert(
        header::CACHE_CONTROL,
        HeaderValue::from_static("public, max-age=31536000, immutable"),
    );
    Ok(r)
}

/// The page's script and style, compiled into the binary.
pub async fn static_file(Path(file): Path<String>) -> ApiResult<Response> {
    let (body, kind): (&'static str, &'static str) = match file.as_str() {
        "study.js" => (
            include_str!("../../../web/static/study.js"),
            "text/javascript; charset=utf-8",
        ),
        "study.css" => (include_str!("../../../web/static/study.css"), "text/css; charset=utf-8"),
        "admin.css" => (include_str!("../../../web/static/admin.css"), "text/css; charset=utf-8"),
        _ => return Err(ApiError::NotFound(format!("no static file {file:?}"))),
    };
    let mut r = (StatusCode::OK, body).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(r)
}
