//! Participants' rights in the dashboard: erasure by the study's owner (from the
//! participant's row, or by the withdrawal code or panel id a participant sends), with
//! the list of what would go before the button that erases, and the consent versions
//! participants agreed to.

use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::extract::{Form, Query, State};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html, see_other};
use crate::http::{ApiError, AppState};
use crate::store::{ErasureReason, Experimenter, Selector};

/// Who to erase: one of a number, a withdrawal code or a panel id (the erase page's
/// query, or its form).
#[derive(Deserialize, Default)]
pub struct Who {
    #[serde(default)]
    participant: Option<String>,
    #[serde(default)]
    code: Option<String>,
    #[serde(default)]
    external_id: Option<String>,
}

impl Who {
    fn selector(&self) -> Result<Selector, HtmlError> {
        let given = |v: &Option<String>| {
            v.as_deref()
                .map(str::trim)
                .filter(|v| !v.is_empty())
                .map(str::to_string)
        };
        match (given(&self.participant), given(&self.code), given(&self.external_id)) {
            (Some(n), None, None) => n.parse().map(Selector::Participant).map_err(|_| {
                HtmlError(ApiError::Invalid(format!(
                    "a participant's number is a whole number, not {:?}",
                    crate::store::cut(&n, 20)
                )))
            }),
            (None, Some(c), None) => Ok(Selector::WithdrawalCode(c)),
            (None, None, Some(x)) => Ok(Selector::ExternalId(x)),
            _ => Err(HtmlError(ApiError::Invalid(
                "name exactly one of: the participant's number, their withdrawal code, or their panel id".into(),
            ))),
        }
    }
}

#[derive(Template)]
#[template(path = "admin/erase.html")]
struct ErasePage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    slug: &'a str,
    participant: i64,
    lines: Vec<String>,
    reasons: Vec<&'static str>,
    /// The reason to preselect (a code comes from a participant's request).
    suggested: &'static str,
}

/// `GET /admin/studies/{slug}/erase?participant=N|code=C|external_id=X`: what erasing
/// the participant would delete, and the form (reason, confirmation) that erases.
pub async fn page(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(who): Query<Who>,
) -> PageResult {
    let study = a.study()?;
    let selector = who.selector()?;
    let plan = state.store.erasure_plan(study.id, &selector).await?;
    if plan.pilot {
        return Err(HtmlError(ApiError::Conflict(format!(
            "participant {} is a pilot run: delete it from the participants list",
            plan.participant
        ))));
    }
    html(ErasePage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &study.slug,
        participant: plan.participant,
        lines: plan.lines(),
        reasons: ErasureReason::ALL.iter().map(|r| r.as_str()).collect(),
        suggested: match selector {
            Selector::WithdrawalCode(_) => "participant-request",
            _ => "",
        },
    })
}

#[derive(Deserialize)]
pub struct EraseForm {
    participant: i64,
    #[serde(default)]
    reason: String,
}

/// `POST /admin/studies/{slug}/erase`: erases the participant (one transaction, a
/// tombstone left), by the owner whose account the tombstone names.
pub async fn erase(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<EraseForm>,
) -> PageResult {
    let study = a.study()?;
    let reason = ErasureReason::parse(&f.reason)?;
    let plan = state
        .store
        .erase(
            study.id,
            &Selector::Participant(f.participant),
            reason,
            &a.session.experimenter.email,
        )
        .await?;
    tracing::info!(study = %study.slug, participant = plan.participant, reason = reason.as_str(), "erased from the dashboard");
    Ok(see_other(&format!(
        "/admin/studies/{}?erased={}#participants",
        study.slug, plan.participant
    )))
}

#[derive(Template)]
#[template(path = "admin/consents.html")]
struct ConsentsPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    slug: &'a str,
    title: &'a str,
    /// (version, language, consent, recorded lines, contact, first consent)
    versions: Vec<(String, String, String, Vec<String>, String, String)>,
    current: String,
}

/// `GET /admin/studies/{slug}/consents`: every consent screen participants agreed to,
/// by version (participants.csv's `consent_version`), and the one shown now.
pub async fn consents(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    let versions = state
        .store
        .consent_versions(study.id)
        .await?
        .into_iter()
        .map(|(v, l, c, r, k, at)| (v, l, c, r.lines().map(str::to_string).collect(), k, at))
        .collect();
    html(ConsentsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &study.slug,
        title: &study.title,
        versions,
        current: crate::consent::ConsentVersion::of(study).version,
    })
}
