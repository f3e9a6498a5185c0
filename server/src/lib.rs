//! Diaphane's study server: the store over SQLite or Postgres ([`store`], all of its
//! SQL), the participant routes and the dashboard ([`http`]), the render worker that
//! turns stimuli into PNGs on demand ([`worker`]), accounts and passwords ([`auth`]),
//! the streaming CSV format ([`export`]), study packages on disk ([`package`]) and
//! uploaded models' files ([`models`]). The
//! study's domain — plans, scoring, statistics — is `diaphane-study`; rendering is
//! `diaphane-renderer`; the command line is the `diaphane` binary.

pub mod auth;
pub mod consent;
pub mod export;
pub mod http;
pub mod models;
pub mod package;
pub mod store;
pub mod worker;
