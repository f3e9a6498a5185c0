//! The study server's HTTP side: the router (built by one function, so tests drive it
//! in-process with `oneshot`), its state, and `serve` with graceful shutdown.

pub mod admin;
mod error;
mod participant;

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};

use axum::Router;
use axum::routing::{get, post};
use diaphane_renderer::ModelRoot;

pub use error::ApiError;

use crate::plan::PlannedTrial;
use crate::store::Store;
use crate::worker::RenderWorker;

/// Largest request body (a trial is a few hundred bytes).
pub const MAX_BODY_BYTES: usize = 64 * 1024;

/// A planned trial with the content hash of its stimulus.
#[derive(Clone, Debug)]
pub struct Planned {
    pub trial: PlannedTrial,
    pub hash: String,
}

/// How the server is deployed.
#[derive(Clone, Debug, Default)]
pub struct ServerOptions {
    /// Mark cookies `Secure` (the site is served over HTTPS, perhaps by a proxy).
    pub secure_cookies: bool,
}

pub struct AppState {
    pub store: Store,
    pub models: Arc<ModelRoot>,
    pub worker: RenderWorker,
    pub options: ServerOptions,
    /// Plans by (study, row, method): every participant of a cell has the same one.
    plans: Mutex<HashMap<(i64, i64, i64), Arc<Vec<Planned>>>>,
}

impl AppState {
    pub fn new(store: Store, models: Arc<ModelRoot>, worker: RenderWorker) -> Arc<AppState> {
        AppState::with_options(store, models, worker, ServerOptions::default())
    }

    pub fn with_options(
        store: Store,
        models: Arc<ModelRoot>,
        worker: RenderWorker,
        options: ServerOptions,
    ) -> Arc<AppState> {
        Arc::new(AppState {
            store,
            models,
            worker,
            options,
            plans: Mutex::new(HashMap::new()),
        })
    }
}

/// Every route: the participant side here, the dashboard's from its route table.
pub fn router(state: Arc<AppState>) -> Router {
    Router::new()
        .merge(admin::router(state.clone()))
        .route("/healthz", get(participant::healthz))
        .route("/s/{slug}", get(participant::start))
        .route("/api/p/{token}", get(participant::progress))
        .route("/api/p/{token}/consent", post(participant::consent))
        .route("/api/p/{token}/register", post(participant::register))
        .route("/api/p/{token}/trials", post(participant::post_trial))
        .route("/api/p/{token}/finish", post(participant::finish))
        .route("/stimuli/{file}", get(participant::stimulus))
        .route("/static/{file}", get(participant::static_file))
        .layer(axum::extract::DefaultBodyLimit::max(MAX_BODY_BYTES))
        .with_state(state)
}

/// Serves until SIGTERM or ctrl-c, then stops accepting and lets requests in flight
/// finish.
pub async fn serve(addr: SocketAddr, state: Arc<AppState>) -> anyhow::Result<()> {
    let listener = tokio::net::TcpListener::bind(addr).await?;
    tracing::info!("serving on http://{}", listener.local_addr()?);
    axum::serve(listener, router(state))
        .with_graceful_shutdown(shutdown_signal())
        .await?;
    tracing::info!("stopped");
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let terminate = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let terminate = std::future::pending::<()>();
    tokio::select! {
        _ = ctrl_c => {},
        _ = terminate => {},
    }
    tracing::info!("shutting down");
}
