//! Pilot runs: an experimenter tries a draft or open study as a participant, through the
//! same pages and code, without entering the data. A pilot is a participant marked
//! `pilot` in its cell of choice (or one at random); it holds no Latin-square cell,
//! counts against no cap, is left out of every statistic and of the default exports,
//! and is deleted with one click.

use std::sync::Arc;

use axum::Extension;
use axum::extract::{Form, Path, State};
use axum::http::{HeaderMap, header};
use axum::response::IntoResponse;
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, see_other};
use crate::http::participant::{cookie_name, participant_cookie};
use crate::http::{ApiError, AppState};
use crate::store::PilotCell;

#[derive(Deserialize)]
pub struct PilotForm {
    /// `random`, or `ROW-METHOD` (1-based, as the fill table numbers them).
    #[serde(default)]
    cell: String,
}

fn cell_of(text: &str) -> Result<PilotCell, HtmlError> {
    let text = text.trim();
    if text.is_empty() || text == "random" {
        return Ok(PilotCell::Random);
    }
    let bad = || {
        HtmlError(ApiError::Invalid(format!(
            "a pilot's cell is \"random\" or ROW-METHOD (1-based, e.g. 2-1), not {:?}",
            crate::store::cut(text, 40)
        )))
    };
    let (r, m) = text.split_once('-').ok_or_else(bad)?;
    let (r, m): (i64, i64) = (r.parse().map_err(|_| bad())?, m.parse().map_err(|_| bad())?);
    if r < 1 || m < 1 {
        return Err(bad());
    }
    Ok(PilotCell::Chosen {
        row: r - 1,
        method: m - 1,
    })
}

/// `POST /admin/studies/{slug}/pilot`: starts a pilot run and opens the participant's
/// page with it (the study's participant cookie is set here, on the same origin).
pub async fn start(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    headers: HeaderMap,
    Form(f): Form<PilotForm>,
) -> PageResult {
    let study = a.study()?;
    let p = state.store.start_pilot(study.id, cell_of(&f.cell)?).await?;
    tracing::info!(study = %study.slug, participant = p.id, row = p.row + 1, method = p.method + 1, "pilot run started");
    let mut r = see_other(&format!("/s/{}", study.slug));
    let secure = crate::http::secure_cookies(&state, &headers);
    if let Some(v) = participant_cookie(&cookie_name(&study.slug), &p.token, secure) {
        r.headers_mut().insert(header::SET_COOKIE, v);
    }
    Ok(r.into_response())
}

/// `POST /admin/studies/{slug}/participants/{id}/delete-pilot`: deletes a pilot run and
/// everything it recorded (a participant who is not a pilot is refused: 409).
pub async fn delete(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, id)): Path<(String, i64)>,
) -> PageResult {
    let study = a.study()?;
    state.store.delete_pilot(study.id, id).await?;
    tracing::info!(study = %study.slug, participant = id, "pilot run deleted");
    Ok(see_other(&format!("/admin/studies/{}#participants", study.slug)))
}
