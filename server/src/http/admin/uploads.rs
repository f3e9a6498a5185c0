//! New studies wait their turn to be verified. Verifying a package renders every scene
//! in every method to check that its answers are true and its labels readable: seconds
//! of both cores for a large one (4 concurrent uploads took 27.7 s each). At most
//! [`VERIFYING_AT_ONCE`] run at once; the rest wait in a bounded queue, and a request
//! whose study is not ready within [`ANSWER_WITHIN`] is sent to a page that shows its
//! place in the queue and refreshes itself until the study exists or the reason it was
//! refused is known.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use askama::Template;
use axum::Extension;
use axum::extract::{Path, State};
use diaphane_generator::StudyPackage;

use super::{Access, HtmlError, PageResult, html, see_other};
use crate::http::{ApiError, AppState};
use crate::store::Experimenter;

/// Verifications running at once: one per core on the 2-core machine the server is
/// sized for, leaving the participants' requests their share.
pub const VERIFYING_AT_ONCE: usize = 2;
/// Studies waiting to be verified, beyond those running; beyond it: 503 + Retry-After.
pub const WAITING_AT_MOST: usize = 16;
/// How long the creating request waits for its study before showing the queue page.
pub const ANSWER_WITHIN: Duration = Duration::from_secs(10);
/// How long a finished job's outcome stays readable.
const KEPT_FOR: Duration = Duration::from_secs(3600);

/// Where a new study is.
#[derive(Clone, Debug, PartialEq)]
pub enum JobState {
    Queued,
    Verifying,
    Created { slug: String },
    Refused { status: u16, message: String },
}

struct Job {
    owner: i64,
    title: String,
    state: tokio::sync::watch::Sender<JobState>,
    finished: Option<Instant>,
}

/// The verification queue ([`AppState::verifications`]).
pub struct Verifications {
    running: Arc<tokio::sync::Semaphore>,
    jobs: Mutex<(u64, HashMap<u64, Job>)>,
}

impl Default for Verifications {
    fn default() -> Self {
        Verifications {
            running: Arc::new(tokio::sync::Semaphore::new(VERIFYING_AT_ONCE)),
            jobs: Mutex::new((0, HashMap::new())),
        }
    }
}

impl Verifications {
    /// Jobs not yet finished, by state: (queued, verifying).
    pub fn load(&self) -> (usize, usize) {
        let jobs = self.jobs.lock().unwrap_or_else(PoisonError::into_inner);
        jobs.1.values().fold((0, 0), |(q, v), j| match *j.state.borrow() {
            JobState::Queued => (q + 1, v),
            JobState::Verifying => (q, v + 1),
            _ => (q, v),
        })
    }

    /// The permits verifications run under (a test holds them to see the queue).
    pub fn running(&self) -> Arc<tokio::sync::Semaphore> {
        self.running.clone()
    }

    /// Queued jobs ahead of `id`.
    fn ahead_of(&self, id: u64) -> usize {
        let jobs = self.jobs.lock().unwrap_or_else(PoisonError::into_inner);
        jobs.1
            .iter()
            .filter(|(k, j)| **k < id && *j.state.borrow() == JobState::Queued)
            .count()
    }

    fn state_of(&self, id: u64, owner: i64) -> Option<(JobState, String)> {
        let jobs = self.jobs.lock().unwrap_or_else(PoisonError::into_inner);
        jobs.1
            .get(&id)
            .filter(|j| j.owner == owner)
            .map(|j| (j.state.borrow().clone(), j.title.clone()))
    }
}

/// Queues a package's verification and import for `a`'s experimenter, and answers as
/// the study page does once the study exists (303 to it, or the reason it was refused)
/// if that happens within [`ANSWER_WITHIN`]; otherwise 303 to its queue page.
pub async fn create_verified(state: &Arc<AppState>, a: &Access, package: StudyPackage) -> PageResult {
    let owner = a.session.experimenter.id;
    let experimenter = a.session.experimenter.clone();
    let (tx, mut rx) = tokio::sync::watch::channel(JobState::Queued);
    let id = {
        let mut jobs = state.verifications.jobs.lock().unwrap_or_else(PoisonError::into_inner);
        let now = Instant::now();
        jobs.1.retain(|_, j| j.finished.is_none_or(|t| now - t < KEPT_FOR));
        let waiting = jobs
            .1
            .values()
            .filter(|j| *j.state.borrow() == JobState::Queued)
            .count();
        if waiting >= WAITING_AT_MOST {
            return Err(HtmlError(ApiError::Busy(30)));
        }
        jobs.0 += 1;
        let id = jobs.0;
        jobs.1.insert(
            id,
            Job {
                owner,
                title: package.title.clone(),
                state: tx,
                finished: None,
            },
        );
        id
    };
    // The job runs to its end whether or not its request is still there to see it.
    let st = state.clone();
    tokio::spawn(async move {
        let outcome = match st.verifications.running.clone().acquire_owned().await {
            Ok(permit) => {
                set(&st, id, JobState::Verifying, false);
                let outcome = verify_and_import(&st, &experimenter, package).await;
                drop(permit);
                outcome
            }
            Err(_) => Err(ApiError::Unavailable(5)),
        };
        let done = match outcome {
            Ok(slug) => JobState::Created { slug },
            Err(e) => JobState::Refused {
                status: e.status().as_u16(),
                message: e.public_message(),
            },
        };
        set(&st, id, done, true);
    });
    let finished = tokio::time::timeout(ANSWER_WITHIN, rx.wait_for(is_finished)).await;
    match finished {
        Ok(Ok(s)) => answer(s.clone()),
        _ => Ok(see_other(&format!("/admin/uploads/{id}"))),
    }
}

fn is_finished(s: &JobState) -> bool {
    matches!(s, JobState::Created { .. } | JobState::Refused { .. })
}

fn set(state: &AppState, id: u64, to: JobState, finished: bool) {
    let mut jobs = state.verifications.jobs.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(j) = jobs.1.get_mut(&id) {
        j.state.send_replace(to);
        if finished {
            j.finished = Some(Instant::now());
        }
    }
}

/// A finished job as the creating request would have answered it.
fn answer(s: JobState) -> PageResult {
    match s {
        JobState::Created { slug } => Ok(see_other(&format!("/admin/studies/{slug}"))),
        JobState::Refused { status, message } => Err(HtmlError(match status {
            409 => ApiError::Conflict(message),
            503 => ApiError::Busy(5),
            s if s >= 500 => ApiError::Reported(message),
            _ => ApiError::Invalid(message),
        })),
        JobState::Queued | JobState::Verifying => unreachable!("answered only once finished"),
    }
}

/// Checks a package (its answers re-derived from the geometry: a hand-edited package
/// with untrue answers is refused with the scene and the reason) and imports it as a
/// draft owned by its creator.
async fn verify_and_import(
    state: &Arc<AppState>,
    owner: &Experimenter,
    package: StudyPackage,
) -> Result<String, ApiError> {
    // A package may use only the uploaded models its importer may use.
    let uploads = state.store.uploads_of_package(owner, &package).await?;
    let models = state.models.clone();
    let checked = package.clone();
    tokio::task::spawn_blocking(move || {
        checked.check().map_err(|e| ApiError::Invalid(e.to_string()))?;
        crate::package::verify_against_models(&checked, &models).map_err(ApiError::from)
    })
    .await
    .map_err(|e| ApiError::Internal(e.to_string()))??;
    let slug = package.slug.clone();
    state.store.import_owned(&package, Some(owner.id)).await?;
    state.store.link_uploads(&slug, &uploads).await?;
    tracing::info!(study = %slug, experimenter = owner.id, "study created");
    Ok(slug)
}

#[derive(Template)]
#[template(path = "admin/upload.html")]
struct UploadPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    title: String,
    /// "queued" or "verifying".
    state: &'static str,
    ahead: usize,
}

/// `GET /admin/uploads/{id}`: a new study's place in the queue, refreshing itself; once
/// it is finished, the study (303) or the reason it was refused. Only its creator sees
/// it (anyone else: 404, as for a job that does not exist).
pub async fn job(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
) -> PageResult {
    let unknown = || {
        HtmlError(ApiError::NotFound(
            "no study is being verified under this address (a restart of the server forgets them: \
             see whether the study is in your list, or upload it again)"
                .into(),
        ))
    };
    let id: u64 = id.parse().map_err(|_| unknown())?;
    let me = &a.session.experimenter;
    let (s, title) = state.verifications.state_of(id, me.id).ok_or_else(unknown)?;
    let label = match s {
        JobState::Queued => "queued",
        JobState::Verifying => "verifying",
        finished => return answer(finished),
    };
    html(UploadPage {
        me,
        csrf: &a.session.csrf_token,
        title,
        state: label,
        ahead: state.verifications.ahead_of(id),
    })
}
