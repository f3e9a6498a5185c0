//! Diaphane's renderer: semi-transparent surfaces peeled into an exact 2.5D layer
//! stack on the GPU (wgpu, headless), with an independent CPU ray-casting reference.
//!
//! The renderer knows nothing of HTTP, databases or studies. Its API:
//! - [`SceneSpec::from_json`] → [`Scene::resolve`] (load the model, fit the view);
//! - [`Engine::render`], the one entry point: the GPU (depth peeling or fragment lists,
//!   the same layers bit for bit) or the exact CPU ray caster, with the layer-strategy
//!   choice and the renderer info a manifest records; [`Engine::render_to_dir`] writes
//!   the 2.5D stack and its manifest;
//! - [`Reference::samples`] to probe what lies under a pixel, and
//!   [`Reference::composite_window`] to look at part of a stimulus;
//! - [`accuracy::measure_spec`]: what every layer budget of a scene costs in accuracy
//!   and saves in time;
//! - [`files::write_atomically`]: how every crate of the workspace writes a file.

pub mod accuracy;
pub mod camera;
pub mod composite;
pub mod effects;
pub mod engine;
pub mod error;
pub mod export;
pub mod files;
pub mod geometry;
pub mod gpu;
pub mod labels;
pub mod layers;
pub mod method;
pub mod modelgen;
pub mod reference;
pub mod scene;
pub mod shading;
pub mod spec;

pub use engine::{Engine, EngineChoice, Rendered, SharedChooser, StrategyChoice, StrategyChooser, StrategyKey};
pub use error::{RenderError, Result};
pub use gpu::{AdapterChoice, AdapterSummary, Capture, GpuImage, GpuRenderer, MAX_FRAGMENTS_PER_PIXEL, RenderPath};
pub use layers::{LayerStack, LayerStats};
pub use method::{MethodError, OwnMethod, StudyMethod};
pub use reference::{ModelGeometry, PixelRect, Reference};
pub use scene::{ModelRoot, Scene};
pub use spec::SceneSpec;

/// Version recorded in manifests and mixed into scene hashes.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");
