//! The GPU renderer: depth peeling or per-pixel fragment lists on wgpu, headless.
//!
//! Where no cue reads a layer's neighbouring pixels and no layer is captured, a render
//! takes the one-pass path (`render_one_pass`): the fragment lists' one geometry pass,
//! then one compute pass (onepass.wgsl) that sorts, groups, shades and composites each
//! pixel in registers, with nothing written per layer. Otherwise it goes per layer:
//! both strategies produce the same layers (docs/peeling.md). Fragment lists first run
//! one geometry pass and a sort (`list.rs`); then, for either, per layer k one
//! submission runs: resolve(k) → peel(k+1) → shade(k) [→ capture(k)], where peel and
//! resolve are geometry passes when peeling and full-screen reads of the lists otherwise,
//! then the host reads peel(k+1)'s occlusion count and stops when it is zero or the
//! budget is spent. Peeling k+1 before shading k means the next sample's depth is
//! known while layer k is shaded (the thesis's "two layers per iteration", needed by
//! depth cues), and it tells for free whether the budget cut anything off.

mod adapter;
mod frame;
mod list;
mod memory;
mod passes;
mod pipelines;
mod readback;
pub mod shader;
mod uniforms;

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use diaphane_cache::Lru;
use serde::Serialize;

pub use adapter::{AdapterChoice, AdapterSummary, headless_environment, list_adapters, quiets_device_select};
pub use list::{FRAGMENT_POOL_BYTES, ListSummary, MAX_FRAGMENTS_PER_PIXEL, NODE_BYTES, SLOT_BYTES, SLOTS_PER_PIXEL};

use crate::effects::plan::EffectPlan;
use crate::error::{RenderError, Result};
use crate::layers::{LayerStack, LayerStats, MAX_STACK_BYTES};
use crate::scene::Scene;
use crate::spec::LayerStrategy;
use frame::{DEPTH_FORMAT, Frame, LAYER_FORMAT, MESH_FORMAT, NEXT_FORMAT, NORMAL_FORMAT, Stage};
use pipelines::*;
use readback::{empty_buffer, filled_buffer, read_buffer};
use shader::SceneConstants;
use uniforms::Vertex;

/// Depth-only peeling passes run at most this deep when measuring depth complexity.
pub const MEASURE_LIMIT: u32 = 1024;

/// What a render reads back besides the RGBA8 composite.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Capture {
    /// Every layer's depth, mesh, normal and colour/opacity (for export and tests).
    pub layers: bool,
    /// The unquantised composite.
    pub composite_f32: bool,
}

impl Capture {
    /// Every layer and the unquantised composite: what comparisons and exports read.
    pub const EVERYTHING: Capture = Capture {
        layers: true,
        composite_f32: true,
    };
    /// The unquantised composite alone: what comparisons of stimuli read.
    pub const COMPOSITE_F32: Capture = Capture {
        layers: false,
        composite_f32: true,
    };
}

/// Wall-clock and (where the adapter has timestamp queries) GPU time per stage.
#[derive(Clone, Debug, Default, Serialize)]
pub struct StageTimings {
    /// Vertex and index upload (0 when the geometry was cached).
    pub upload_ms: f64,
    /// Peeling, resolving, shading and compositing every layer, including the wait for
    /// each layer's occlusion count.
    pub layers_ms: f64,
    /// Background blend and quantisation.
    pub finish_ms: f64,
    /// Copying the composite to the host.
    pub readback_ms: f64,
    /// Reading captured layers on the host (mapping and unpadding; 0 without capture).
    /// The GPU-side copies run inside the layer submissions.
    pub capture_ms: f64,
    /// GPU execution time per stage from timestamp queries.
    pub gpu: Option<GpuStageTimes>,
    /// Geometry passes submitted (two per layer plus depth-only passes).
    pub geometry_passes: u32,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct GpuStageTimes {
    pub peel_ms: f64,
    pub resolve_ms: f64,
    pub shade_ms: f64,
    pub finish_ms: f64,
    /// Fragment lists only: the geometry pass that fills them, and their sort.
    pub collect_ms: f64,
    pub sort_ms: f64,
    /// One-pass path only: the compute pass that sorts, shades and composites.
    pub one_pass_ms: f64,
}

impl GpuStageTimes {
    /// Every stage's GPU time.
    pub fn total_ms(&self) -> f64 {
        self.peel_ms
            + self.resolve_ms
            + self.shade_ms
            + self.finish_ms
            + self.collect_ms
            + self.sort_ms
            + self.one_pass_ms
    }
}

/// The result of a GPU render.
pub struct GpuImage {
    pub width: u32,
    pub height: u32,
    /// Straight-alpha RGBA8, rows top to bottom.
    pub composite_rgba8: Vec<u8>,
    pub composite: Option<Vec<[f32; 4]>>,
    pub stack: Option<LayerStack>,
    pub stats: LayerStats,
    pub timings: StageTimings,
    /// The strategy that formed the layers (never `Auto`).
    pub strategy: LayerStrategy,
    /// Why `Auto` did not get fragment lists, when it did not.
    pub strategy_note: Option<String>,
    /// Whether the layers were composited in one pass or one by one.
    pub path: RenderPath,
    /// Why the path was taken (the plan, the capture, the strategy or the adapter).
    pub path_reason: String,
    /// What the fragment lists held (fragment-list renders only).
    pub lists: Option<ListSummary>,
}

/// A model's vertices and indices on the GPU, shared by every scene of that model.
struct GpuGeometry {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// Per mesh: first index, index count, base vertex.
    ranges: Vec<(u32, u32, i32)>,
}

/// Which pass a compiled shading variant is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum ShadePass {
    /// The per-layer shade pass, with or without the per-layer capture stores.
    Layer { capture: bool },
    /// The one-pass composite, with or without the f32 composite, reading slots or lists;
    /// `background`: its entry point that computes the background for the tiles
    /// without fragments (slots only).
    OnePass {
        keep_f32: bool,
        slots: bool,
        background: bool,
    },
}

/// Shader variant: the plan's structure and the pass decide what is compiled
/// (`shader::shade_source`, `shader::one_pass_source`), the scene's constants how.
type ShadeKey = (String, ShadePass, SceneConstants);

/// How a GPU render formed and composited its layers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum RenderPath {
    /// One geometry pass (the fragment lists' collect) and one compute pass that sorts,
    /// groups, shades and composites every pixel in registers: nothing per layer.
    OnePass,
    /// Per layer an image (depth, normal, mesh) that the shade pass reads: needed where a
    /// cue reads a layer's neighbouring pixels, or where the layers are captured.
    PerLayer,
}

impl RenderPath {
    pub fn name(self) -> &'static str {
        match self {
            RenderPath::OnePass => "one-pass",
            RenderPath::PerLayer => "per-layer",
        }
    }
}

/// Shade-pass variants kept compiled (a server fed arbitrary specs stays bounded).
const SHADE_CACHE: usize = 64;

/// Geometry cache size: models a render worker keeps on the GPU.
const GEOMETRY_CACHE: usize = 8;

pub struct GpuRenderer {
    adapter: AdapterSummary,
    device: wgpu::Device,
    queue: wgpu::Queue,
    timestamps: bool,
    lost: Arc<AtomicBool>,
    frame_layout: wgpu::BindGroupLayout,
    layer_layout: wgpu::BindGroupLayout,
    shade_layout: wgpu::BindGroupLayout,
    finish_layout: wgpu::BindGroupLayout,
    shade_pipeline_layout: wgpu::PipelineLayout,
    /// The one-pass composite's own group (group 0; group 1 is the lists'), and its
    /// pipeline layout: present with the lists.
    one_pass_layout: Option<(wgpu::BindGroupLayout, wgpu::PipelineLayout)>,
    peel: [wgpu::RenderPipeline; 2],
    resolve: [wgpu::RenderPipeline; 2],
    shade: Mutex<Lru<ShadeKey, wgpu::ComputePipeline>>,
    finish: [wgpu::ComputePipeline; 2],
    geometry: Mutex<Lru<String, Arc<GpuGeometry>>>,
    /// Present where the adapter has `primitive_index` (the lists' tie-break needs it).
    lists: Option<list::ListPipelines>,
    /// The fragment node pool, kept between renders (see list.rs).
    pool: memory::Kept<list::Pool>,
    /// Nodes the pool may hold: the declared bound within the adapter's limits.
    pool_bound: u64,
    /// The pixels' fragment slots (one-pass path), kept between renders like the pool.
    slots: memory::Kept<list::Slots>,
    /// Slots the slot arrays may hold: the pool's declared bound in bytes, each array
    /// within the adapter's limits.
    slot_bound: u64,
    /// Slots per pixel a one-pass render of a new model or size starts with
    /// ([`SLOTS_PER_PIXEL`] unless set; 0: lists only).
    slots_per_pixel: AtomicU32,
    /// Slots per pixel that served each (model, width, height) (0: the lists).
    slot_hints: Mutex<Lru<(String, u32, u32), u32>>,
}

/// Models × sizes whose slot counts are remembered.
const SLOT_HINTS: usize = 256;

impl GpuRenderer {
    /// Whether this adapter can form layers from fragment lists.
    pub fn has_fragment_lists(&self) -> bool {
        self.lists.is_some()
    }

    /// Sets the fragment slots per pixel that one-pass renders start with, and forgets
    /// what earlier renders needed (0: no slots, every fragment goes to the pool's lists).
    /// The image does not depend on it; only the time and the memory do.
    pub fn set_slots_per_pixel(&self, slots: u32) {
        // More than eight would mean the lists (`list::slots_for`); eight is meant.
        self.slots_per_pixel
            .store(slots.min(list::MAX_SLOTS_PER_PIXEL), Ordering::Relaxed);
        self.slot_hints.lock().unwrap_or_else(PoisonError::into_inner).clear();
    }

    /// The most fragment slots per pixel a one-pass render of `pixels` pixels may have on
    /// this adapter: [`list::MAX_SLOTS_PER_PIXEL`], or fewer where the memory bound or
    /// the adapter's largest storage binding holds fewer. A scene whose deepest pixel
    /// needs more takes the lists.
    pub fn slots_that_fit(&self, pixels: u64) -> u32 {
        match self.slot_bound / pixels.max(1) {
            n if n >= list::MAX_SLOTS_PER_PIXEL as u64 => list::MAX_SLOTS_PER_PIXEL,
            n if n >= list::SLOTS_PER_PIXEL as u64 => list::SLOTS_PER_PIXEL,
            _ => 0,
        }
    }

    /// Fragments the node pool may hold on this adapter.
    pub fn fragment_pool_bound(&self) -> u64 {
        self.pool_bound
    }

    /// Whether the device was lost (driver reset, GPU removed): every render fails from
    /// then on, and the owner should make a new renderer.
    pub fn is_lost(&self) -> bool {
        self.lost.load(Ordering::SeqCst)
    }

    pub fn adapter(&self) -> &AdapterSummary {
        &self.adapter
    }

    /// Whether GPU stage times come from timestamp queries (else only wall time).
    pub fn has_timestamps(&self) -> bool {
        self.timestamps
    }

    /// Shade-pass variants compiled so far (one per effect set that scenes used).
    pub fn compiled_shade_variants(&self) -> usize {
        self.shade.lock().unwrap_or_else(PoisonError::into_inner).len()
    }

    /// Runs a one-binding-in, one-binding-out compute shader over `invocations` threads
    /// (workgroups of 64) and returns its output buffer. For the test harness that checks
    /// the WGSL formulas against their Rust mirrors; not used by rendering.
    #[doc(hidden)]
    pub fn run_compute_for_tests(
        &self,
        source: &str,
        entry: &str,
        input: &[u8],
        output_bytes: usize,
        invocations: u32,
    ) -> Result<Vec<u8>> {
        let device = &self.device;
        let validation = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("harness"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("harness"),
            layout: None,
            module: &module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            cache: None,
        });
        let buffer = |label, size: u64, usage| empty_buffer(device, label, size, usage);
        use wgpu::BufferUsages as B;
        let inputs = buffer("harness in", input.len() as u64, B::STORAGE | B::COPY_DST);
        self.queue.write_buffer(&inputs, 0, input);
        let outputs = buffer("harness out", output_bytes as u64, B::STORAGE | B::COPY_SRC);
        let read = buffer("harness read", output_bytes as u64, B::COPY_DST | B::MAP_READ);
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("harness"),
            layout: &pipeline.get_bind_group_layout(0),
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: inputs.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: outputs.as_entire_binding(),
                },
            ],
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let mut pass = encoder.begin_compute_pass(&Default::default());
            pass.set_pipeline(&pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(invocations.div_ceil(64), 1, 1);
        }
        encoder.copy_buffer_to_buffer(&outputs, 0, &read, 0, output_bytes as u64);
        self.queue.submit([encoder.finish()]);
        if let Some(e) = pollster::block_on(validation.pop()) {
            return Err(RenderError::Gpu(e.to_string()));
        }
        readback::map_all(device, &[&read])?;
        read_buffer(&read)
    }

    /// Renders `scene` by depth peeling.
    pub fn render(&self, scene: &Scene, capture: Capture) -> Result<GpuImage> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(RenderError::Gpu("the GPU device was lost; restart the renderer".into()));
        }
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let result = self.render_with_strategy(scene, capture);
        let oom = pollster::block_on(oom.pop());
        let validation = pollster::block_on(validation.pop());
        if let Some(e) = oom {
            return Err(RenderError::Gpu(format!("out of GPU memory: {e}")));
        }
        if let Some(e) = validation {
            return Err(RenderError::Gpu(format!("{e}")));
        }
        result
    }

    /// The path a fragment-list render of `scene` takes, and why: one pass unless a
    /// cue reads a layer's neighbouring pixels or the layers are captured.
    pub fn lists_path(scene: &Scene, capture: Capture) -> (RenderPath, String) {
        if capture.layers {
            (
                RenderPath::PerLayer,
                "the layers are captured (the 2.5D stack is exported)".into(),
            )
        } else if let Some(why) = scene.effects.neighbour_reason() {
            (RenderPath::PerLayer, why.into())
        } else {
            (
                RenderPath::OnePass,
                "no cue reads a layer's neighbouring pixels and no layer is captured".into(),
            )
        }
    }
}

// The render worker shares one renderer between threads.
const _: () = {
    const fn is_send_sync<T: Send + Sync>() {}
    is_send_sync::<GpuRenderer>()
};
