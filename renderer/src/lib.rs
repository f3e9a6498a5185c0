//! Diaphane's renderer: semi-transparent surfaces peeled into an exact 2.5D layer
//! stack on the GPU (wgpu, headless), with an independent CPU ray-casting reference.
//!
//! The renderer knows nothing of HTTP, databases or studies. Its API:
//! - [`SceneSpec::from_json`] → [`Scene::resolve`] (load the model, fit the view);
//! - [`GpuRenderer::render`] (depth peeling) or [`Reference::render`] (exact ray casting);
//! - [`Reference::samples`] to probe what lies under a pixel;
//! - [`export::write`] for the files of the 2.5D stack and the manifest.

pub mod camera;
pub mod composite;
pub mod effects;
pub mod error;
pub mod export;
pub mod fuzzing;
pub mod geometry;
pub mod gpu;
pub mod labels;
pub mod layers;
pub mod modelgen;
pub mod reference;
pub mod scene;
pub mod shading;
pub mod spec;

pub use error::{RenderError, Result};
pub use gpu::{AdapterChoice, AdapterSummary, Capture, GpuImage, GpuRenderer, MAX_FRAGMENTS_PER_PIXEL};
pub use layers::{LayerStack, LayerStats};
pub use reference::{ModelGeometry, PixelRect, Reference};
pub use scene::{ModelRoot, Scene};
pub use spec::SceneSpec;

/// Version recorded in manifests and mixed into scene hashes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
