//! Diaphane's benchmarks and gallery, on the public APIs of the other crates: rendering
//! by model size and strategy, what each effect costs, PNG encoding ([`render`]), what
//! a layer budget costs in accuracy ([`accuracy`]), trial ingestion against the
//! database's own ceiling ([`ingest`]), the statistics of a large study
//! ([`analysis`]) and the dashboard's results page over a database holding one
//! ([`results`]), a long session of participants at human pace against a running
//! server ([`soak`]), and the effect gallery ([`gallery`]). Benchmarks report; they assert
//! nothing about time.

pub mod accuracy;
pub mod analysis;
pub mod gallery;
pub mod ingest;
pub mod render;
pub mod results;
pub mod soak;
