//! The participant's routes: the study link, the JSON API the page drives, stimuli and
//! the page's static files. The browser reports what the participant did; the server
//! scores it from ground truth.

use std::sync::Arc;

use askama::Template;
use axum::Json;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{Html, IntoResponse, Response};
use diaphane_i18n::Language;
use diaphane_study::Part;
use diaphane_study::plan::Answer;
use diaphane_study::quality::{DeviceRecord, TrialSignals};
use diaphane_study::scoring::{self, TrialResponse};
use serde::{Deserialize, Serialize};

use super::plans::plan_of_cell;
use super::{ApiError, AppState, Planned, cookie};
use crate::store::{
    Join, NewTrial, Participant, ParticipantState, StoreError, Study, check_idempotency_key, check_time_ms, unix_now,
};

type ApiResult<T> = Result<T, ApiError>;

/// `ok` when the database answers and the open studies' plans are computed; 503
/// "warming" (with Retry-After) while a server that just started computes them, so that
/// a proxy or compose's health check sends it nobody yet.
pub async fn healthz(State(state): State<Arc<AppState>>) -> ApiResult<Response> {
    state
        .store
        .list()
        .await
        .map_err(|e| ApiError::Internal(format!("database: {e:#}")))?;
    if state.plans.warming() {
        let mut r = (StatusCode::SERVICE_UNAVAILABLE, "warming").into_response();
        r.headers_mut()
            .insert(header::RETRY_AFTER, HeaderValue::from_static("1"));
        return Ok(r);
    }
    Ok("ok".into_response())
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
    slug: &'a str,
    /// Empty until the participant has agreed (the page then joins by POST).
    token: &'a str,
    /// The study's language: `lang`, and the words shown before the page's script runs.
    lang: &'a str,
    loading: String,
    noscript: String,
}

#[derive(Template)]
#[template(path = "message.html")]
struct MessagePage<'a> {
    lang: &'a str,
    title: &'a str,
    message: &'a str,
}

pub(crate) fn cookie_name(slug: &str) -> String {
    format!("diaphane_{}", slug.replace('-', "_"))
}

/// Study pages are for the people given the link: never indexed or followed.
const NO_INDEX: HeaderValue = HeaderValue::from_static("noindex, nofollow");

/// A page that says one thing, in `lang`: the catalogue's `{key}-title` and `{key}-text`.
fn message(status: StatusCode, lang: Language, key: &str) -> Response {
    let title = diaphane_i18n::message(lang, &format!("{key}-title"), &[]);
    let text = diaphane_i18n::message(lang, &format!("{key}-text"), &[]);
    let page = MessagePage {
        lang: lang.code(),
        title: &title,
        message: &text,
    }
    .render()
    .unwrap_or_else(|_| text.clone());
    let mut r = (status, Html(page)).into_response();
    r.headers_mut().insert("x-robots-tag", NO_INDEX);
    r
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
        message(StatusCode::NOT_FOUND, Language::English, "page-not-found")
    }
}

/// The path exists, the method does not: 405, in the same two forms.
pub async fn method_not_allowed(method: axum::http::Method, uri: axum::http::Uri) -> Response {
    if is_api(&uri) {
        ApiError::MethodNotAllowed(format!("{} does not take {method}", uri.path())).into_response()
    } else {
        message(StatusCode::METHOD_NOT_ALLOWED, Language::English, "page-not-allowed")
    }
}

impl LinkParams {
    fn join(self, study: &Study, join_key: Option<String>) -> Join {
        Join {
            join_key,
            // A study that requires Prolific's link takes its participant id only from
            // PROLIFIC_PID (a plain `pid` would let the requirement be met by hand).
            external_id: if study.prolific_study_id.is_some() {
                self.prolific_pid
            } else {
                self.prolific_pid.or(self.pid)
            },
            external_study: self.study_id,
            external_session: self.session_id,
            now: unix_now(),
        }
    }
}

/// What a participant is told when the link cannot be followed, written for them in
/// the study's language (English when there is no study to say which).
fn refusal(e: StoreError, lang: Language) -> Response {
    match e {
        StoreError::NotFound(_) => message(StatusCode::NOT_FOUND, lang, "study-not-found"),
        StoreError::NotOpen(_) => message(StatusCode::NOT_FOUND, lang, "study-not-open"),
        StoreError::Finished(_) => message(StatusCode::GONE, lang, "study-taken"),
        StoreError::Withdrawn(_) => message(StatusCode::GONE, lang, "study-withdrawn"),
        // What the link lacks is the store's message, in English for the log; the
        // participant is told what to do.
        StoreError::Invalid(m) => {
            tracing::info!("a study link was refused: {}", crate::store::cut(&m, 200));
            message(StatusCode::UNPROCESSABLE_ENTITY, lang, "link-unusable")
        }
        StoreError::Conflict(_) => message(StatusCode::CONFLICT, lang, "in-progress"),
        other => {
            // The server's own trouble: logged as any, and a page (not JSON) that says
            // what to do.
            let status = ApiError::from(other).into_response().status();
            message(status, lang, "try-later")
        }
    }
}

/// `/s/{slug}`: the study's page. A participant who has joined (by this study's cookie,
/// or by the panel id they joined with) resumes; anyone else gets the welcome and
/// consent screen, and **nothing is created**: the participant and their cell exist
/// from the consent POST ([`join`]) on, so a chat app's link preview or a crawler holds
/// no cell.
pub async fn start(
    State(state): State<Arc<AppState>>,
    Path(slug): Path<String>,
    Query(q): Query<LinkParams>,
    headers: HeaderMap,
) -> Response {
    let name = cookie_name(&slug);
    let study = match state.store.study(&slug).await {
        Ok(s) => s,
        Err(e) => return refusal(e, Language::English),
    };
    let lang = study.language();
    let secure = super::secure_cookies(&state, &headers);
    // A participant who has this study's cookie resumes (or is told they are done). An
    // unknown token is a fresh visitor; any other failure must not start a second session.
    let known = match cookie(&headers, &name) {
        Some(token) => match state.store.participant(&token, unix_now()).await {
            Ok(p) => Some(p),
            Err(StoreError::NotFound(_)) => None,
            Err(e) => return refusal(e, lang),
        },
        None => None,
    };
    if let Some(p) = known
        && p.study_id == study.id
    {
        return match p.state {
            ParticipantState::Started => page(&study, &p.token, &name, secure),
            // The experimenter who piloted it is told where it went, not thanked.
            _ if p.pilot => message(StatusCode::OK, lang, "pilot-finished"),
            // Withdrawn (with answers kept): told so, not thanked for finishing.
            ParticipantState::Excluded if p.withdrawn => message(StatusCode::GONE, lang, "study-withdrawn"),
            _ => refusal(StoreError::Finished(String::new()), lang),
        };
    }
    match state.store.resume(&slug, &q.join(&study, None)).await {
        Ok(Some(p)) => page(&study, &p.token, &name, secure),
        Ok(None) => page(&study, "", &name, secure),
        Err(e) => refusal(e, lang),
    }
}

fn page(study: &Study, token: &str, cookie_name: &str, secure: bool) -> Response {
    let lang = study.language();
    let html = match (ParticipantPage {
        title: &study.title,
        slug: &study.slug,
        token,
        lang: lang.code(),
        loading: diaphane_i18n::message(lang, "page-loading", &[]),
        noscript: diaphane_i18n::message(lang, "page-noscript", &[]),
    })
    .render()
    {
        Ok(h) => h,
        Err(e) => return ApiError::Internal(format!("template: {e}")).into_response(),
    };
    let mut r = Html(html).into_response();
    if !token.is_empty()
        && let Some(v) = participant_cookie(cookie_name, token, secure)
    {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r.headers_mut().insert("x-robots-tag", NO_INDEX);
    r
}

pub(crate) fn participant_cookie(cookie_name: &str, token: &str, secure: bool) -> Option<HeaderValue> {
    let c = format!(
        "{cookie_name}={token}; Path=/; Max-Age=2592000; HttpOnly; SameSite=Lax{}",
        if secure { "; Secure" } else { "" }
    );
    HeaderValue::from_str(&c).ok()
}

/// What the welcome screen shows before anyone has joined.
#[derive(Serialize)]
pub struct WelcomeView {
    slug: String,
    title: String,
    consent: String,
    contact: String,
    /// `[width, height]`, CSS pixels, either orientation.
    min_screen: [i64; 2],
    /// The smallest displayed stimulus, CSS pixels (part of the minimum screen).
    min_stimulus_px: i64,
    /// Ask for fullscreen at the start of each part.
    fullscreen: bool,
    /// Whether participants come through Prolific (the page's withdrawal path).
    panel: bool,
    /// What the study records, from its settings ([`crate::consent::recorded`]): shown
    /// under the researcher's consent text.
    recorded: Vec<String>,
    /// "It takes about N minutes.", estimated from the plan ([`crate::consent`]).
    duration: String,
    /// The study's language (`en`, `cs`, `en-XA`): the page's catalogue and `lang`.
    language: diaphane_i18n::Language,
    /// The hash of everything this screen shows ([`crate::consent::ConsentVersion`]):
    /// the page posts it back with the consent, and a stale one is refused.
    consent_version: String,
}

impl WelcomeView {
    async fn of(state: &AppState, study: &Study) -> ApiResult<WelcomeView> {
        let duration = state.estimate(study).await?.sentence(study.language());
        let shown = crate::consent::ConsentVersion::of(study);
        Ok(WelcomeView {
            recorded: shown.recorded,
            consent_version: shown.version,
            language: study.language(),
            duration,
            slug: study.slug.clone(),
            title: study.title.clone(),
            consent: study.consent_text.clone(),
            contact: study.contact_text.clone(),
            min_screen: study.min_screen,
            min_stimulus_px: study.min_stimulus_px,
            fullscreen: study.fullscreen,
            panel: study.prolific_study_id.is_some(),
        })
    }
}

/// `GET /api/s/{slug}`: the study's welcome (title, consent, contact, minimum screen).
/// Creates nothing; a study that is not open answers 404 as its page does.
pub async fn welcome(State(state): State<Arc<AppState>>, Path(slug): Path<String>) -> ApiResult<Json<WelcomeView>> {
    let study = state.store.study(&slug).await?;
    if study.status != crate::store::StudyStatus::Open {
        return Err(ApiError::NotFound(
            "this study is not taking participants at the moment".into(),
        ));
    }
    Ok(Json(WelcomeView::of(&state, &study).await?))
}

/// The link's panel ids, as the page posts them back with the consent.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JoinPost {
    #[serde(default, rename = "PROLIFIC_PID")]
    prolific_pid: Option<String>,
    #[serde(default, rename = "STUDY_ID")]
    study_id: Option<String>,
    #[serde(default, rename = "SESSION_ID")]
    session_id: Option<String>,
    #[serde(default)]
    pid: Option<String>,
    /// The page's random key for this browser's consent: posted again (a retry, a
    /// second tab), it resumes the participant it created.
    #[serde(default)]
    join_key: Option<String>,
    /// The participant's device at consent: read leniently ([`device_of`]), so that a
    /// malformed record never blocks the join.
    #[serde(default)]
    device: Option<serde_json::Value>,
    /// The consent version the page showed (the welcome view's `consent_version`): an
    /// older one is refused with `stale-consent`, and the page shows the current one.
    /// A client that shows no consent screen of its own (an API client, a test) may
    /// leave it out; the current version is recorded.
    #[serde(default)]
    consent_version: Option<String>,
}

/// Joins one study takes per 15 minutes from everyone together: a launch on a panel
/// brings hundreds in minutes, a script thousands in seconds.
pub const JOINS_PER_STUDY: u32 = 5_000;

/// Resume-code attempts one client address may make per study in 15 minutes: enough
/// for a person's typos, far too few to guess one of 31¹⁰ codes.
pub const RESUMES_PER_ADDRESS: u32 = 10;
/// Resume-code attempts per study in 15 minutes from everyone together.
pub const RESUMES_PER_STUDY: u32 = 1_000;

#[derive(Serialize)]
pub struct JoinAck {
    token: String,
    /// The code that continues this participation on another browser (`ABCDE-FGHJK`):
    /// shown at consent, stored only as a hash. A consent posted again issues a new one.
    #[serde(skip_serializing_if = "Option::is_none")]
    resume_code: Option<String>,
    /// The code with which the participant can later ask for erasure (`W-ABCD-EFGH`):
    /// shown from consent on, stored only as a hash ([`crate::store::Selector`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    withdrawal_code: Option<String>,
}

fn joined_response(state: &AppState, headers: &HeaderMap, slug: &str, ack: JoinAck) -> Response {
    let cookie = participant_cookie(&cookie_name(slug), &ack.token, super::secure_cookies(state, headers));
    let mut r = Json(ack).into_response();
    if let Some(v) = cookie {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// An anonymous JSON post's body (`what` names it in errors: "a join"), read up to
/// `limit` bytes: a JSON object, and only an object (serde reads a JSON array as a
/// struct too), as `T`.
async fn object_body<T: serde::de::DeserializeOwned>(
    request: axum::extract::Request,
    limit: usize,
    what: &str,
) -> ApiResult<T> {
    let body = axum::body::to_bytes(request.into_body(), limit)
        .await
        .map_err(|_| ApiError::TooLarge(format!("{what} is at most {limit} bytes")))?;
    let v: serde_json::Value =
        serde_json::from_slice(&body).map_err(|e| ApiError::Invalid(format!("{what} is JSON: {e}")))?;
    if !v.is_object() {
        return Err(ApiError::Invalid(format!("{what} is a JSON object")));
    }
    serde_json::from_value(v).map_err(|e| ApiError::Invalid(format!("{what}: {e}")))
}

/// Counts one anonymous write of `kind` against `limiter` for the study and for the
/// client's address (IPv6 by its /64), before anything is written: 429 + Retry-After
/// beyond either limit.
fn count_attempt(
    limiter: &super::LoginLimiter,
    kind: &str,
    study_id: i64,
    client: Option<std::net::IpAddr>,
    per_study: u32,
    per_address: u32,
) -> ApiResult<()> {
    let mut keys = vec![(format!("{kind}-study:{study_id}"), per_study)];
    if let Some(ip) = client {
        keys.push((format!("{kind}-ip:{study_id}:{}", super::client_group(ip)), per_address));
    }
    limiter.attempt(&keys, unix_now()).map_err(ApiError::TooManyAttempts)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ResumePost {
    code: String,
}

/// `POST /api/s/{slug}/resume {"code"}`: continues a participation on this browser with
/// the resume code shown at its consent, and sets the study's cookie. Attempts are
/// limited per address and per study ([`RESUMES_PER_ADDRESS`], [`RESUMES_PER_STUDY`],
/// 429 + Retry-After), counted before the code is looked at; a wrong code and a
/// malformed one are answered alike (404).
pub async fn resume_with_code(
    State(state): State<Arc<AppState>>,
    Path(slug): Path<String>,
    headers: HeaderMap,
    request: axum::extract::Request,
) -> ApiResult<Response> {
    let client = super::client_address(&state, &headers, request.extensions());
    let b: ResumePost = object_body(request, 1024, "a resume (a JSON object {\"code\": \"ABCDE-FGHJK\"})").await?;
    let study = state.store.study(&slug).await?;
    count_attempt(
        &state.resumes,
        "resume",
        study.id,
        client,
        RESUMES_PER_STUDY,
        RESUMES_PER_ADDRESS,
    )?;
    let p = state.store.resume_with_code(&slug, &b.code, unix_now()).await?;
    Ok(joined_response(
        &state,
        &headers,
        &slug,
        JoinAck {
            token: p.token,
            resume_code: None,
            withdrawal_code: None,
        },
    ))
}

/// `POST /api/s/{slug}/join`: the participant agreed to the consent text. Creates the
/// participant (consented) in the least-filled cell, or resumes the one their panel id
/// joined with, and sets the study's cookie.
pub async fn join(
    State(state): State<Arc<AppState>>,
    Path(slug): Path<String>,
    headers: HeaderMap,
    request: axum::extract::Request,
) -> ApiResult<Response> {
    let client = super::client_address(&state, &headers, request.extensions());
    let b: JoinPost = object_body(request, super::MAX_BODY_BYTES, "a join").await?;
    let study = state.store.study(&slug).await?;
    // Joins are anonymous writes that hold a cell: limited per client address (the
    // study's setting; a lab behind one NAT address raises it) and per study, as logins
    // are, before anything is written.
    count_attempt(
        &state.joins,
        "join",
        study.id,
        client,
        JOINS_PER_STUDY,
        u32::try_from(study.joins_per_address).unwrap_or(u32::MAX),
    )?;
    let link = LinkParams {
        prolific_pid: b.prolific_pid,
        study_id: b.study_id,
        session_id: b.session_id,
        pid: b.pid,
    };
    // The device is a record, not a condition of taking part: one out of range (an
    // odd browser) is logged and left out, and the participant joins.
    let device = b
        .device
        .and_then(|d| device_of(&state, d, &format!("consent to {slug}")));
    // The consent they agreed to is the one their page showed: if the text, the contact
    // or a setting in the list changed since, they read it again first.
    let shown = crate::consent::ConsentVersion::of(&study);
    if b.consent_version.as_deref().is_some_and(|v| v != shown.version) {
        return Err(ApiError::Refused(
            StatusCode::CONFLICT,
            "stale-consent",
            "the consent text changed since this page showed it; read the current one and agree again".into(),
        ));
    }
    let joined = state
        .store
        .join_consented(&slug, &link.join(&study, b.join_key))
        .await?;
    state.store.record_consent_version(study.id, &shown).await?;
    state
        .store
        .set_consent_version(joined.participant().id, &shown.version)
        .await?;
    if let Some(d) = &device {
        // Once per participant: a consent posted again keeps the first record.
        state.store.record_device(joined.participant().id, "", d).await?;
    }
    let resume_code = state.store.issue_resume_code(joined.participant()).await?;
    // Only the first join issues one: a consent posted again (a retry, a second tab)
    // must not make the code another tab shows worthless.
    let withdrawal_code = state.store.issue_withdrawal_code(joined.participant()).await?;
    let ack = JoinAck {
        token: joined.participant().token.clone(),
        resume_code: Some(resume_code),
        withdrawal_code,
    };
    Ok(joined_response(&state, &headers, &slug, ack))
}

/// The participant of a token, with their study.
async fn who(state: &AppState, token: &str) -> ApiResult<(Participant, Study)> {
    if !crate::store::is_token(token) {
        return Err(ApiError::NotFound("unknown participant".into()));
    }
    Ok(state.store.participant_and_study(token, unix_now()).await?)
}

/// The plan of the participant's cell ([`super::plans::plan_of_cell`]: computed once).
async fn plan_of(state: &Arc<AppState>, p: &Participant, study: &Study) -> ApiResult<Arc<Vec<Planned>>> {
    plan_of_cell(state, study.id, &study.package, p.row, p.method).await
}

#[derive(Serialize)]
pub struct TrialView {
    key: String,
    part: Part,
    practice: bool,
    /// 1-based place in the session (what `trials.csv` calls `position`).
    position: usize,
    stimulus: String,
    size: [u32; 2],
    gauge: Option<[u32; 2]>,
    /// Shape trials: the gauge's seeded starting orientation, `[slant, tilt]` degrees.
    gauge_start_deg: Option<[f64; 2]>,
    /// Depth trials: the left and the right label's texts, for the answer buttons.
    labels: Option<[String; 2]>,
    /// Text trials on a depth scene: which label to retype (`left` or `right`).
    #[serde(skip_serializing_if = "Option::is_none")]
    text_side: Option<diaphane_generator::Side>,
    /// Practice trials only: the right answer, shown after the participant's own (and
    /// in the part's instructions). A test trial's answer never leaves the server.
    feedback: Option<Feedback>,
    /// Attention checks: the instruction the page writes on the stimulus. (Nothing else
    /// tells a check from a trial.)
    #[serde(skip_serializing_if = "Option::is_none")]
    instruction: Option<String>,
    /// Text trials: whether a typed answer may omit the label's diacritics (the
    /// recipe's `forgive_diacritics`), so that a practice's feedback scores as the
    /// server does.
    #[serde(skip_serializing_if = "Option::is_none")]
    forgive_diacritics: Option<bool>,
}

/// The answer of a practice trial, as the page shows it.
#[derive(Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Feedback {
    Normal([f64; 3]),
    Closer(diaphane_generator::Side),
    Text(String),
}

/// Slant of a gauge's starting orientation, degrees: tilted enough that the needle is
/// visible (at 0° it points at the viewer and is a dot), short of edge-on.
pub const GAUGE_START_SLANT_DEG: std::ops::Range<f64> = 20.0..60.0;

/// The gauge's starting orientation in one participant's trial, `[slant, tilt]` in
/// degrees: slant uniform in [`GAUGE_START_SLANT_DEG`], tilt uniform in [−180, 180).
/// Seeded by the participant's token and the trial's key, so a reload starts the same
/// gauge the same way and the server knows (and stores) the start without trusting the
/// browser; different participants start a trial differently, which is what removes the
/// start's bias from the mean.
pub fn gauge_start_deg(token: &str, trial_key: &str) -> [f64; 2] {
    let mut h = blake3::Hasher::new();
    h.update(b"diaphane gauge start v1\0");
    h.update(token.as_bytes());
    h.update(b"\0");
    h.update(trial_key.as_bytes());
    let bytes = h.finalize();
    let b = bytes.as_bytes();
    // 53 random bits each: a uniform f64 in [0, 1).
    let unit = |k: usize| {
        let mut w = [0u8; 8];
        w.copy_from_slice(&b[k..k + 8]);
        (u64::from_le_bytes(w) >> 11) as f64 / (1u64 << 53) as f64
    };
    let span = GAUGE_START_SLANT_DEG.end - GAUGE_START_SLANT_DEG.start;
    [GAUGE_START_SLANT_DEG.start + span * unit(0), -180.0 + 360.0 * unit(8)]
}

#[derive(Serialize)]
pub struct ProgressView {
    study: WelcomeView,
    /// A pilot run: the page says so on every screen.
    pilot: bool,
    state: &'static str,
    consented: bool,
    registered: bool,
    trials: Vec<TrialView>,
    answered: Vec<String>,
    done: Option<DoneView>,
}

#[derive(Serialize)]
pub struct DoneView {
    completion_code: String,
    redirect_url: Option<String>,
}

/// Everything the page needs to run (or resume) the participant's session; no answers
/// but the practice trials'.
pub async fn progress(State(state): State<Arc<AppState>>, Path(token): Path<String>) -> ApiResult<Json<ProgressView>> {
    let (p, study) = who(&state, &token).await?;
    // A withdrawn participant's page says so (and forgets what it kept), on every load.
    if p.withdrawn {
        return Err(StoreError::Withdrawn("you withdrew from this study; nothing more is recorded".into()).into());
    }
    let planned = plan_of(&state, &p, &study).await?;
    let answered = state.store.answered(p.id).await?;
    Ok(Json(ProgressView {
        study: WelcomeView::of(&state, &study).await?,
        pilot: p.pilot,
        state: p.state.as_str(),
        consented: p.consented,
        registered: p.registered(),
        trials: planned
            .iter()
            .enumerate()
            .map(|(i, t)| TrialView {
                key: t.trial.key.clone(),
                part: t.trial.part,
                practice: t.trial.practice,
                position: i + 1,
                stimulus: format!("/stimuli/{}.png", t.hash),
                size: t.trial.size,
                gauge: t.trial.gauge,
                gauge_start_deg: (t.trial.part == Part::Shape).then(|| gauge_start_deg(&p.token, &t.trial.key)),
                labels: t.trial.labels.clone(),
                text_side: t.trial.text_side,
                feedback: t.trial.practice.then(|| match &t.trial.answer {
                    Answer::Normal(n) => Feedback::Normal(*n),
                    Answer::Closer(side) => Feedback::Closer(*side),
                    Answer::Text(text) => Feedback::Text(text.clone()),
                }),
                instruction: t.trial.instruction.clone(),
                forgive_diacritics: (t.trial.part == Part::Text)
                    .then_some(study.package.generator.recipe.forgive_diacritics),
            })
            .collect(),
        answered,
        done: (p.state == ParticipantState::Finished).then(|| done_view(&study, &p)),
    }))
}

/// The done screen's code and redirect. A pilot run is shown the code (to check it) but
/// never sent on: a panel's redirect would report a completion that is no participant's.
fn done_view(study: &Study, p: &Participant) -> DoneView {
    DoneView {
        completion_code: study.completion_code.clone(),
        redirect_url: study.redirect_url.clone().filter(|_| !p.pilot),
    }
}

fn started(p: &Participant) -> ApiResult<()> {
    if p.withdrawn {
        return Err(StoreError::Withdrawn("you withdrew from this study; nothing more is recorded".into()).into());
    }
    match p.state {
        ParticipantState::Started => Ok(()),
        _ => Err(ApiError::Gone("this participation has ended".into())),
    }
}

/// What the page may post with a consent given after joining (a pilot's, or one that
/// an older page left unrecorded): the version it showed.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConsentPost {
    #[serde(default)]
    consent_version: Option<String>,
}

/// `POST /api/p/{token}/consent`: the participant who exists already (a pilot) agrees;
/// the version they were shown is checked and recorded as at a join.
pub async fn consent(
    State(state): State<Arc<AppState>>,
    Path(token): Path<String>,
    body: Option<Json<ConsentPost>>,
) -> ApiResult<StatusCode> {
    let (p, study) = who(&state, &token).await?;
    started(&p)?;
    let shown = crate::consent::ConsentVersion::of(&study);
    let posted = body.and_then(|Json(b)| b.consent_version);
    if posted.as_deref().is_some_and(|v| v != shown.version) {
        return Err(ApiError::Refused(
            StatusCode::CONFLICT,
            "stale-consent",
            "the consent text changed since this page showed it; read the current one and agree again".into(),
        ));
    }
    state.store.consent(p.id).await?;
    state.store.record_consent_version(study.id, &shown).await?;
    state.store.set_consent_version(p.id, &shown.version).await?;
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
    /// What the page measured while the stimulus was shown (absent from older pages).
    #[serde(default)]
    signals: TrialSignals,
    /// The device, when any of its values changed since the last record: read leniently
    /// ([`device_of`]), so that a malformed record never costs the answer.
    #[serde(default)]
    device: Option<serde_json::Value>,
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
        self.signals.check().map_err(|e| ApiError::Invalid(e.to_string()))?;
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
    if !crate::store::is_token(&token) {
        return Err(ApiError::NotFound("unknown participant".into()));
    }
    let now = unix_now();
    let me = state.store.identity(&token, now).await?;
    let package = state.store.package_of(me.study_id).await?;
    t.validate()?;
    let planned = plan_of_cell(&state, me.study_id, &package, me.row, me.method).await?;
    let Some((index, pt)) = planned.iter().enumerate().find(|(_, x)| x.trial.key == t.trial_key) else {
        return Err(ApiError::Invalid(format!(
            "{:?} is not one of your trials",
            t.trial_key
        )));
    };
    let text = scoring::TextComparison {
        forgive_diacritics: package.generator.recipe.forgive_diacritics,
    };
    let scores =
        scoring::score_with(&pt.trial.answer, &t.response, text).map_err(|e| ApiError::Invalid(e.to_string()))?;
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
        position: index as i64 + 1,
        gauge_start_deg: (pt.trial.part == Part::Shape).then(|| gauge_start_deg(&token, &t.trial_key)),
        attention_check: pt.trial.attention_check,
        signals: t.signals.clone(),
    };
    if state.store.insert_trial_if_registered(me.id, &new).await?.is_some() {
        record_device_of(&state, me.id, &new.trial_key, t.device.as_ref()).await?;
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
    // On this path too: a retry after a failed record (stored once per trial key).
    record_device_of(&state, p.id, &new.trial_key, t.device.as_ref()).await?;
    Ok(Json(TrialAck {
        trial_key: stored.trial_key,
        stored: stored.created,
    }))
}

/// A trial's device record, when the page sent one. One that is malformed or out of
/// range is logged, counted and left out: the answer it came with is stored whatever the
/// device said.
async fn record_device_of(
    state: &AppState,
    participant: i64,
    trial_key: &str,
    d: Option<&serde_json::Value>,
) -> ApiResult<()> {
    let Some(d) = d else { return Ok(()) };
    match device_of(
        state,
        d.clone(),
        &format!("participant {participant}, trial {trial_key}"),
    ) {
        Some(d) => Ok(state.store.record_device(participant, trial_key, &d).await?),
        None => Ok(()),
    }
}

/// Most characters of a client's input a log line carries.
const LOGGED_INPUT_CHARS: usize = 300;

/// A device record as the page sent it, or `None` (logged, cut to a few hundred
/// characters, and counted in [`AppState::malformed_devices`]) when it is not one: a
/// missing or extra field, a fraction of a pixel, a value out of range. The device is a
/// record, not a condition of taking part.
fn device_of(state: &AppState, v: serde_json::Value, with: &str) -> Option<DeviceRecord> {
    // The log never holds the record's values: its user agent (and a malformed value
    // that may be anything) would be personal data that an erasure could not reach.
    // It names the fields sent, and a range check's complaint (numbers only).
    let parsed = match serde_json::from_value::<DeviceRecord>(v.clone()) {
        Ok(d) => d.checked().map_err(|e| e.to_string()),
        Err(_) => Err("it does not parse as a device record".to_string()),
    };
    match parsed {
        Ok(d) => Some(d),
        Err(e) => {
            let n = state
                .malformed_devices
                .fetch_add(1, std::sync::atomic::Ordering::Relaxed)
                + 1;
            let fields: Vec<String> = match &v {
                serde_json::Value::Object(m) => m.keys().map(|k| crate::store::cut(k, 40)).collect(),
                other => vec![format!("not an object but {}", json_kind(other))],
            };
            tracing::warn!(
                malformed_device_records = n,
                "a device record left out ({with}): {}; its fields: {}",
                crate::store::cut(&e, LOGGED_INPUT_CHARS),
                crate::store::cut(&fields.join(", "), LOGGED_INPUT_CHARS)
            );
            None
        }
    }
}

fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

/// Ends the session once every trial is answered; returns the completion code (or
/// the study's redirect).
pub async fn finish(State(state): State<Arc<AppState>>, Path(token): Path<String>) -> ApiResult<Json<DoneView>> {
    let (p, study) = who(&state, &token).await?;
    if p.state == ParticipantState::Finished {
        return Ok(Json(done_view(&study, &p)));
    }
    p.may_post()?;
    let planned = plan_of(&state, &p, &study).await?;
    let answered: std::collections::BTreeSet<String> = state.store.answered(p.id).await?.into_iter().collect();
    let missing = planned.iter().filter(|t| !answered.contains(&t.trial.key)).count();
    if missing > 0 {
        return Err(ApiError::Conflict(format!("{missing} trials are not answered yet")));
    }
    state.store.finish(p.id).await?;
    Ok(Json(done_view(&study, &p)))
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

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #[test]
        fn gauge_starts_are_seeded_and_in_range(token in "[0-9a-f]{32}", key in "shape:[a-z0-9-]{1,20}:[0-9]{1,2}") {
            let [slant, tilt] = gauge_start_deg(&token, &key);
            proptest::prop_assert!(GAUGE_START_SLANT_DEG.contains(&slant), "slant {}", slant);
            proptest::prop_assert!((-180.0..180.0).contains(&tilt), "tilt {}", tilt);
            proptest::prop_assert_eq!(gauge_start_deg(&token, &key), [slant, tilt]);
        }
    }

    #[test]
    fn gauge_starts_spread_over_their_range() {
        // 2,000 trials: every tenth of the slant range and every 36° of tilt is used,
        // roughly equally (a uniform start, not one orientation).
        let mut slants = [0usize; 10];
        let mut tilts = [0usize; 10];
        for i in 0..2000 {
            let [s, t] = gauge_start_deg(&format!("{i:032x}"), "shape:x:0");
            slants[((s - 20.0) / 4.0) as usize] += 1;
            tilts[((t + 180.0) / 36.0) as usize] += 1;
        }
        for n in slants.iter().chain(&tilts) {
            assert!((140..=260).contains(n), "{slants:?} {tilts:?}");
        }
        assert_ne!(gauge_start_deg("a", "shape:x:0"), gauge_start_deg("a", "shape:x:1"));
    }
}
