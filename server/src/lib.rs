//! Diaphane's application crate: the `diaphane` command line, and (as the platform
//! grows) the study server. The binary in `main.rs` only calls [`cli::main`].

pub mod accuracy;
pub mod analysis;
pub mod auth;
pub mod bench;
pub mod cli;
pub mod design;
pub mod export;
pub mod gallery;
pub mod http;
pub mod ingest;
pub mod mixed;
pub mod package;
pub mod plan;
pub mod plot;
pub mod render;
pub mod scoring;
pub mod stats;
pub mod store;
pub mod worker;
