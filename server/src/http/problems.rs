//! The participant page's way out: what it reports when it cannot get past something (a
//! stimulus that keeps failing, an error in the page), and the withdrawal it then
//! offers. A report is an anonymous write, so it is bounded like every other: its body
//! (a few KB), its fields (cut), and its rate per client address and per study.

use std::sync::Arc;

use axum::Json;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, StatusCode};
use serde::{Deserialize, Serialize};

use super::{ApiError, AppState, client_address, client_group};
use crate::store::{NewProblem, ParticipantState, Withdrawal, cut, unix_now};

/// Largest problem report body (bytes): a message and a trial key, not a log file.
pub const MAX_PROBLEM_BODY: usize = 4 * 1024;
/// Reports one client address may send per [`super::LoginLimiter::WINDOW_S`] (a page sends
/// one per screen it could not get past, and once per retry after it).
pub const PROBLEMS_PER_CLIENT: u32 = 20;
/// Reports one study takes per window from everyone together.
pub const PROBLEMS_PER_STUDY: u32 = 2_000;

/// What the page posts.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProblemPost {
    /// Shown to the participant and logged here, so that the two can be matched.
    reference: String,
    /// `stimulus`, `error` or `network`.
    kind: String,
    #[serde(default)]
    detail: String,
    #[serde(default)]
    trial_key: String,
    /// The participant's token, when they have joined.
    #[serde(default)]
    token: Option<String>,
}

/// `POST /api/s/{slug}/problems`: a page could not get past something. Logged (cut)
/// with its reference, kept for the monitor; 204 whether kept or over the study's cap.
pub async fn report(
    State(state): State<Arc<AppState>>,
    Path(slug): Path<String>,
    headers: HeaderMap,
    request: axum::extract::Request,
) -> Result<StatusCode, ApiError> {
    let client = client_address(&state, &headers, request.extensions());
    let bytes = axum::body::to_bytes(request.into_body(), MAX_PROBLEM_BODY)
        .await
        .map_err(|_| ApiError::TooLarge(format!("a problem report is at most {MAX_PROBLEM_BODY} bytes")))?;
    let b: ProblemPost =
        serde_json::from_slice(&bytes).map_err(|e| ApiError::Invalid(format!("a problem report: {e}")))?;
    let study = state.store.study(&slug).await?;
    let mut keys = vec![(format!("problem-study:{}", study.id), PROBLEMS_PER_STUDY)];
    if let Some(ip) = client {
        keys.push((format!("problem-ip:{}", client_group(ip)), PROBLEMS_PER_CLIENT));
    }
    state
        .problems
        .attempt(&keys, unix_now())
        .map_err(ApiError::TooManyAttempts)?;
    let problem = NewProblem {
        reference: b.reference,
        kind: b.kind,
        detail: b.detail,
        trial_key: b.trial_key,
    }
    .checked()?;
    // A token of this study names the participant; anything else is an anonymous report.
    let participant = match b.token.as_deref() {
        Some(t) if crate::store::is_token(t) => match state.store.participant(t, unix_now()).await {
            Ok(p) if p.study_id == study.id => Some(p.id),
            _ => None,
        },
        _ => None,
    };
    let kept = state.store.record_problem(study.id, participant, &problem).await?;
    tracing::warn!(
        study = %slug,
        participant,
        reference = %problem.reference,
        kind = %problem.kind,
        trial = %problem.trial_key,
        kept,
        "a participant's page reported a problem: {}",
        cut(&problem.detail, 300)
    );
    Ok(StatusCode::NO_CONTENT)
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WithdrawPost {
    /// The problem's reference the participant withdrew from, when there was one.
    #[serde(default)]
    reference: Option<String>,
    /// The page came through Prolific's link (PROLIFIC_PID): the participant returns the
    /// study there. Only chooses the words of the way out.
    #[serde(default)]
    from_panel: bool,
    /// Keep the answers given so far (left out of every statistic), or delete them
    /// (erased, with a tombstone). Required: the page asks, and no default would be the
    /// participant's choice.
    keep: bool,
}

/// How the participant leaves, as the study is set up.
#[derive(Debug, Serialize)]
pub struct Withdrawn {
    /// `panel`: they came through Prolific and return the study there; `code`: the
    /// study's completion code is how they tell the researcher they took part.
    how: &'static str,
    completion_code: Option<String>,
    contact: String,
    /// Whether their answers were deleted (their choice).
    erased: bool,
}

/// `POST /api/p/{token}/withdraw`: the participant withdraws, from the link on every
/// screen or the problem screen, keeping their answers or deleting them. Answered with
/// the way out the study offers. The token is dead afterwards: its posts get 410 (kept)
/// or 404 (erased: nothing of it is left to say it ended).
pub async fn withdraw(
    State(state): State<Arc<AppState>>,
    Path(token): Path<String>,
    body: Result<Json<WithdrawPost>, axum::extract::rejection::JsonRejection>,
) -> Result<Json<Withdrawn>, ApiError> {
    let Json(b) = body?;
    if !crate::store::is_token(&token) {
        return Err(ApiError::NotFound("unknown participant".into()));
    }
    let (p, study) = state.store.participant_and_study(&token, unix_now()).await?;
    if p.state != ParticipantState::Started {
        return Err(ApiError::Refused(
            StatusCode::GONE,
            "withdrawn",
            "this participation has ended already".into(),
        ));
    }
    let why = match b.reference.as_deref() {
        Some(r) => format!("a problem they could not get past (reference {})", cut(r, 32)),
        None => "their own choice".to_string(),
    };
    let outcome = state.store.withdraw(&p, &why, b.keep).await?;
    // The log names the study and the participant's number, never a panel id.
    match outcome {
        Withdrawal::Kept => {
            tracing::info!(study = %study.slug, participant = p.id, "a participant withdrew, keeping their answers: {why}")
        }
        Withdrawal::Erased => {
            tracing::info!(study = %study.slug, "a participant withdrew and their data were erased: {why}")
        }
        Withdrawal::AlreadyEnded => {}
    }
    let from_panel = study.prolific_study_id.is_some() || b.from_panel;
    Ok(Json(Withdrawn {
        how: if from_panel { "panel" } else { "code" },
        completion_code: (!from_panel).then(|| study.completion_code.clone()),
        contact: study.contact_text.clone(),
        erased: outcome == Withdrawal::Erased,
    }))
}
