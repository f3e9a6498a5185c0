//! The study's downloads: `trials.csv` and `participants.csv` (without pilot runs unless
//! asked for), and the codebook that describes every column of both, as a page and as
//! `codebook.csv`, from the one column table that writes the files
//! ([`crate::export::TRIAL_COLUMNS`], [`crate::export::PARTICIPANT_COLUMNS`]).

use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::body::Body;
use axum::extract::{Query, State};
use axum::http::{HeaderValue, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html};
use crate::export::{Column, ExportOptions, PARTICIPANT_COLUMNS, TRIAL_COLUMNS};
use crate::http::{ApiError, AppState};
use crate::store::{Experimenter, Study};

/// `?pilots=1`: include the pilot runs, with a `pilot` column; `?sharing=1`: the
/// de-identified version, fit to share ([`crate::export::Identifying`]).
#[derive(Deserialize, Default)]
pub struct DownloadQuery {
    #[serde(default)]
    pilots: Option<String>,
    #[serde(default)]
    sharing: Option<String>,
}

impl DownloadQuery {
    fn options(&self) -> ExportOptions {
        let on = |v: &Option<String>| matches!(v.as_deref(), Some("1" | "true" | "on"));
        ExportOptions {
            include_pilots: on(&self.pilots),
            deidentify: on(&self.sharing),
            participant: None,
        }
    }
}

/// A file name for a header: the slug with anything but `[A-Za-z0-9_-]` made `_`.
fn file_name(study: &Study, what: &str) -> String {
    format!(
        "attachment; filename=\"{}-{what}.csv\"",
        study
            .slug
            .replace(|c: char| !c.is_ascii_alphanumeric() && c != '-' && c != '_', "_"),
    )
}

/// A CSV download, streamed from the database through a bounded channel. At most
/// `state.exports` run at once (each holds a database connection: the participants'
/// requests must not wait behind slow downloads); beyond that, 503 with Retry-After.
fn csv_response(
    state: &Arc<AppState>,
    study: &Study,
    trials: bool,
    opts: ExportOptions,
) -> Result<Response, HtmlError> {
    let permit = state
        .exports
        .clone()
        .try_acquire_owned()
        .map_err(|_| HtmlError(ApiError::Busy(10)))?;
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<axum::body::Bytes, std::io::Error>>(8);
    let store = state.store.clone();
    let slug = study.slug.clone();
    tokio::spawn(async move {
        let _permit = permit;
        let mut sink = crate::export::ChannelSink(tx.clone());
        let result = if trials {
            store.export_trials_to(&slug, &mut sink, opts).await
        } else {
            store.export_participants_to(&slug, &mut sink, opts).await
        };
        if let Err(e) = result {
            tracing::error!(study = %slug, "CSV export failed: {e}");
            // The body ends in an error: the client sees a broken download, not a short file.
            let _ = tx.send(Err(std::io::Error::other(e.to_string()))).await;
        }
    });
    let stream = futures_util::stream::unfold(rx, |mut rx| async move { rx.recv().await.map(|item| (item, rx)) });
    let mut r = Response::new(Body::from_stream(stream));
    csv_headers(
        &mut r,
        &file_name(
            study,
            match (trials, opts.deidentify) {
                (true, false) => "trials",
                (true, true) => "trials-for-sharing",
                (false, false) => "participants",
                (false, true) => "participants-for-sharing",
            },
        ),
    );
    Ok(r)
}

fn csv_headers(r: &mut Response, disposition: &str) {
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("text/csv; charset=utf-8"),
    );
    if let Ok(v) = HeaderValue::from_str(disposition) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
}

pub async fn trials_csv(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(q): Query<DownloadQuery>,
) -> PageResult {
    csv_response(&state, a.study()?, true, q.options())
}

pub async fn participants_csv(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(q): Query<DownloadQuery>,
) -> PageResult {
    csv_response(&state, a.study()?, false, q.options())
}

/// `codebook.csv`: the same for every study (the columns do not depend on one), named
/// after the study so that it lands beside its downloads.
pub async fn codebook_csv(Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    let mut r = crate::export::codebook_csv().into_response();
    csv_headers(&mut r, &file_name(study, "codebook"));
    Ok(r)
}

#[derive(Template)]
#[template(path = "admin/codebook.html")]
struct CodebookPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    slug: &'a str,
    title: &'a str,
    files: Vec<(&'static str, &'static str, &'static [Column])>,
}

/// The codebook as a page: each file's columns with type, unit and meaning.
pub async fn codebook(Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    html(CodebookPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &study.slug,
        title: &study.title,
        files: vec![
            ("trials.csv", "trials", TRIAL_COLUMNS),
            ("participants.csv", "participants", PARTICIPANT_COLUMNS),
        ],
    })
}
