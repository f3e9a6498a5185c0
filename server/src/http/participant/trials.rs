//! A participant's run once joined: progress and the next trial, consent, registration,
//! posted trials with their device record, finishing, and the stimuli.

use super::*;

#[derive(Serialize)]
pub struct TrialView {
    pub(crate) key: String,
    pub(crate) part: Part,
    pub(crate) practice: bool,
    /// 1-based place in the session (what `trials.csv` calls `position`).
    pub(crate) position: usize,
    pub(crate) stimulus: String,
    pub(crate) size: [u32; 2],
    pub(crate) gauge: Option<[u32; 2]>,
    /// Shape trials: the gauge's seeded starting orientation, `[slant, tilt]` degrees.
    pub(crate) gauge_start_deg: Option<[f64; 2]>,
    /// Depth trials: the left and the right label's texts, for the answer buttons.
    pub(crate) labels: Option<[String; 2]>,
    /// Text trials on a depth scene: which label to retype (`left` or `right`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) text_side: Option<diaphane_generator::Side>,
    /// Practice trials only: the right answer, shown after the participant's own (and
    /// in the part's instructions). A test trial's answer never leaves the server.
    pub(crate) feedback: Option<Feedback>,
    /// Attention checks: the instruction the page writes on the stimulus. (Nothing else
    /// tells a check from a trial.)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) instruction: Option<String>,
    /// Text trials: whether a typed answer may omit the label's diacritics (the
    /// recipe's `forgive_diacritics`), so that a practice's feedback scores as the
    /// server does.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(crate) forgive_diacritics: Option<bool>,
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
    pub(crate) study: WelcomeView,
    /// A pilot run: the page says so on every screen.
    pub(crate) pilot: bool,
    pub(crate) state: &'static str,
    pub(crate) consented: bool,
    pub(crate) registered: bool,
    pub(crate) trials: Vec<TrialView>,
    pub(crate) answered: Vec<String>,
    pub(crate) done: Option<DoneView>,
}

#[derive(Serialize)]
pub struct DoneView {
    pub(crate) completion_code: String,
    pub(crate) redirect_url: Option<String>,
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
pub(crate) fn done_view(study: &Study, p: &Participant) -> DoneView {
    DoneView {
        completion_code: study.completion_code.clone(),
        redirect_url: study.redirect_url.clone().filter(|_| !p.pilot),
    }
}

pub(crate) fn started(p: &Participant) -> ApiResult<()> {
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
    pub(crate) consent_version: Option<String>,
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
    pub(crate) age: i64,
    pub(crate) gender: String,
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
    crate::http::text::check_text("gender", &r.gender)?;
    state.store.register(p.id, r.age, &r.gender).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// What the participant did in one trial, as the page posts it.
#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrialPost {
    pub(crate) idempotency_key: String,
    pub(crate) trial_key: String,
    /// From the stimulus being painted to the answer, measured in the browser.
    pub(crate) time_ms: f64,
    pub(crate) response: TrialResponse,
    /// What the page measured while the stimulus was shown (absent from older pages).
    #[serde(default)]
    pub(crate) signals: TrialSignals,
    /// The device, when any of its values changed since the last record: read leniently
    /// ([`device_of`]), so that a malformed record never costs the answer.
    #[serde(default)]
    pub(crate) device: Option<serde_json::Value>,
}

impl TrialPost {
    /// What a post must be, whoever sent it: the store's own rules for the key and the
    /// time (the same ones its inserts check).
    pub(crate) fn validate(&self) -> ApiResult<()> {
        crate::http::text::check_text("the idempotency key", &self.idempotency_key)?;
        crate::http::text::check_text("the trial key", &self.trial_key)?;
        if let Some(text) = &self.response.text {
            crate::http::text::check_text("the typed answer", text)?;
        }
        check_idempotency_key(&self.idempotency_key)?;
        check_time_ms(self.time_ms)?;
        self.signals.check().map_err(|e| ApiError::Invalid(e.to_string()))?;
        Ok(())
    }
}

#[derive(Serialize)]
pub struct TrialAck {
    pub(crate) trial_key: String,
    /// False when this post repeated one already stored.
    pub(crate) stored: bool,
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
pub(crate) async fn record_device_of(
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
pub(crate) const LOGGED_INPUT_CHARS: usize = 300;

/// A device record as the page sent it, or `None` (logged, cut to a few hundred
/// characters, and counted in [`AppState::malformed_devices`]) when it is not one: a
/// missing or extra field, a fraction of a pixel, a value out of range. The device is a
/// record, not a condition of taking part.
pub(crate) fn device_of(state: &AppState, v: serde_json::Value, with: &str) -> Option<DeviceRecord> {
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

pub(crate) fn json_kind(v: &serde_json::Value) -> &'static str {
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
