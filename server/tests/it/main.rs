//! The server's integration tests, one binary: each file a module (compiling and
//! linking the same axum, sqlx and tokio code once instead of once per file). The tests
//! that need a process of their own stay apart: `upload_memory` (its figure is the
//! process's peak memory), `logs` (it installs the process's log subscriber) and
//! `browser` (Chromium, its own harness).

mod admin;
mod analysis_cache;
mod export;
mod fuzz;
mod group_commit;
mod hardening;
mod http;
mod limits;
mod odd_clients;
mod panel_ids;
mod participants;
mod problems;
mod render_jobs;
mod restart;
mod stimulus_store;
mod store;
mod uploads;
mod worker;
