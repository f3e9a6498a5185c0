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

mod trials;

pub use trials::*;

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
