//! Diaphane's study domain, with no IO beyond reading a CSV: the balanced Latin square
//! of a study ([`design`]), a participant's sequence of trials ([`plan`]), the parts and
//! the variables they measure ([`part`]), scoring from ground truth ([`scoring`]), the
//! statistics ([`stats`], [`mixed`]), a study's analysis ([`analysis`]) and its SVG
//! charts ([`plot`]), and the columns of the files it exports and reads ([`columns`]). The study server feeds it trials from its database, `diaphane
//! analyze` from a CSV; both get the same numbers.

pub mod analysis;
pub mod columns;
pub mod design;
pub mod mixed;
pub mod part;
pub mod plan;
pub mod plot;
pub mod quality;
pub mod scoring;
pub mod stats;

pub use part::{Part, Var};
