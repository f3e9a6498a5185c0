//! Visual cues and their combination (thesis chapter 2): the formulas as Rust mirrors
//! (`ops`, `cues`), the opacity expression of a scene (`expr`), and the plan that turns
//! a scene's enabled effects into the shade shader it needs (`plan`). The WGSL twins of
//! the formulas are in `effects.wgsl`; the GPU harness test checks the two agree.

pub mod cues;
pub mod expr;
pub mod ops;
pub mod plan;

/// The WGSL library of every formula, included by the shade shader and the harness.
pub const LIBRARY_WGSL: &str = include_str!("effects.wgsl");
