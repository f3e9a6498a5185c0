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
mod readback;
pub mod shader;
mod uniforms;

use std::sync::atomic::{AtomicBool, AtomicU32, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Instant;

use serde::Serialize;

pub use adapter::{AdapterChoice, AdapterSummary, headless_environment, list_adapters, quiets_device_select};
pub use list::{FRAGMENT_POOL_BYTES, ListSummary, MAX_FRAGMENTS_PER_PIXEL, NODE_BYTES, SLOT_BYTES, SLOTS_PER_PIXEL};

use crate::effects::plan::EffectPlan;
use crate::error::{RenderError, Result};
use crate::layers::{LayerStack, LayerStats, MAX_STACK_BYTES};
use crate::scene::Scene;
use crate::spec::LayerStrategy;
use frame::{DEPTH_FORMAT, Frame, LAYER_FORMAT, MESH_FORMAT, NEXT_FORMAT, NORMAL_FORMAT, Stage};
use readback::read_buffer;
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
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
    shade: Mutex<Vec<(ShadeKey, wgpu::ComputePipeline)>>,
    finish: [wgpu::ComputePipeline; 2],
    geometry: Mutex<Vec<(String, Arc<GpuGeometry>)>>,
    /// Present where the adapter has `primitive_index` (the lists' tie-break needs it).
    lists: Option<list::ListPipelines>,
    /// The fragment node pool, kept between renders (see list.rs).
    pool: Mutex<Option<list::Pool>>,
    /// Nodes the pool may hold: the declared bound within the adapter's limits.
    pool_bound: u64,
    /// The pixels' fragment slots (one-pass path), kept between renders like the pool.
    slots: Mutex<Option<list::Slots>>,
    /// Slots the slot arrays may hold: the pool's declared bound in bytes, each array
    /// within the adapter's limits.
    slot_bound: u64,
    /// Slots per pixel a one-pass render of a new model or size starts with
    /// ([`SLOTS_PER_PIXEL`] unless set; 0: lists only).
    slots_per_pixel: AtomicU32,
    /// Slots per pixel that served each (model, width, height) (0: the lists).
    slot_hints: Mutex<std::collections::HashMap<(String, u32, u32), u32>>,
}

/// Models × sizes whose slot counts are remembered.
const SLOT_HINTS: usize = 256;

fn texture_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    sample_type: wgpu::TextureSampleType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Texture {
            sample_type,
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

fn storage_texture_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    format: wgpu::TextureFormat,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::StorageTexture {
            access: wgpu::StorageTextureAccess::WriteOnly,
            format,
            view_dimension: wgpu::TextureViewDimension::D2,
        },
        count: None,
    }
}

pub(crate) fn buffer_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BufferBindingType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

impl GpuRenderer {
    /// Opens the adapter `choice` selects and compiles the fixed pipelines.
    pub fn new(choice: &AdapterChoice) -> Result<GpuRenderer> {
        let (_instance, adapter) = adapter::choose(choice)?;
        let info = AdapterSummary::from_info(&adapter.get_info());
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let primitive_index = adapter.features().contains(wgpu::Features::PRIMITIVE_INDEX);
        let mut required_features = wgpu::Features::empty();
        if timestamps {
            required_features |= wgpu::Features::TIMESTAMP_QUERY;
        }
        if primitive_index {
            required_features |= wgpu::Features::PRIMITIVE_INDEX;
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("diaphane"),
            required_features,
            required_limits: adapter.limits(),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Gpu(format!("opening {}: {e}", info.label())))?;
        device.on_uncaptured_error(Arc::new(|e| tracing::error!("uncaptured GPU error: {e}")));
        let lost = Arc::new(AtomicBool::new(false));
        {
            let lost = lost.clone();
            device.set_device_lost_callback(move |reason, msg| {
                tracing::error!("GPU device lost ({reason:?}): {msg}");
                lost.store(true, Ordering::SeqCst);
            });
        }

        let frag = wgpu::ShaderStages::FRAGMENT;
        let both = wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT;
        let comp = wgpu::ShaderStages::COMPUTE;
        let uniform = wgpu::BufferBindingType::Uniform;
        let frame_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[
                buffer_entry(0, both, uniform),
                texture_entry(1, frag, wgpu::TextureSampleType::Depth),
                texture_entry(2, frag, wgpu::TextureSampleType::Float { filterable: false }),
            ],
        });
        let layer_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("layer depth"),
            entries: &[texture_entry(0, frag, wgpu::TextureSampleType::Depth)],
        });
        let shade_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shade"),
            entries: &[
                buffer_entry(0, comp, uniform),
                buffer_entry(1, comp, wgpu::BufferBindingType::Storage { read_only: true }),
                texture_entry(2, comp, wgpu::TextureSampleType::Depth),
                texture_entry(3, comp, wgpu::TextureSampleType::Float { filterable: false }),
                texture_entry(4, comp, wgpu::TextureSampleType::Uint),
                buffer_entry(5, comp, wgpu::BufferBindingType::Storage { read_only: false }),
                storage_texture_entry(6, comp, LAYER_FORMAT),
                texture_entry(7, comp, wgpu::TextureSampleType::Depth),
                storage_texture_entry(8, comp, NEXT_FORMAT),
            ],
        });
        let finish_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("finish"),
            entries: &[
                buffer_entry(0, comp, uniform),
                buffer_entry(1, comp, wgpu::BufferBindingType::Storage { read_only: true }),
                buffer_entry(2, comp, wgpu::BufferBindingType::Storage { read_only: false }),
                buffer_entry(3, comp, wgpu::BufferBindingType::Storage { read_only: false }),
            ],
        });

        let peel_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("peel.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                format!("{}\n{}", include_str!("raster.wgsl"), include_str!("peel.wgsl")).into(),
            ),
        });
        let finish_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("finish.wgsl"),
            source: wgpu::ShaderSource::Wgsl(
                format!("{}\n{}", include_str!("background.wgsl"), include_str!("finish.wgsl")).into(),
            ),
        });

        let peel_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("peel"),
            bind_group_layouts: &[Some(&frame_layout)],
            immediate_size: 0,
        });
        let resolve_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("resolve"),
            bind_group_layouts: &[Some(&frame_layout), Some(&layer_layout)],
            immediate_size: 0,
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2],
        };
        let primitive = wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            front_face: wgpu::FrontFace::Ccw,
            // Transparent surfaces show their back faces too.
            cull_mode: None,
            ..Default::default()
        };
        let depth_state = wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        };
        let make_render = |first: bool, resolve: bool| {
            // Labels possible: peeling is the fallback path, compiled once per renderer.
            let [labels] = SceneConstants::raster(true);
            let constants = [("FIRST_LAYER", if first { 1.0 } else { 0.0 }), labels];
            let options = wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            };
            let targets = [
                Some(wgpu::ColorTargetState {
                    format: NORMAL_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                }),
                Some(wgpu::ColorTargetState {
                    format: MESH_FORMAT,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                }),
            ];
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(match (first, resolve) {
                    (true, false) => "peel first",
                    (false, false) => "peel",
                    (true, true) => "resolve first",
                    (false, true) => "resolve",
                }),
                layout: Some(if resolve { &resolve_layout } else { &peel_layout }),
                vertex: wgpu::VertexState {
                    module: &peel_module,
                    entry_point: Some("vs_main"),
                    compilation_options: options.clone(),
                    buffers: &[Some(vertex_layout.clone())],
                },
                primitive,
                depth_stencil: Some(depth_state.clone()),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &peel_module,
                    entry_point: Some(if resolve { "fs_resolve" } else { "fs_peel" }),
                    compilation_options: options,
                    targets: if resolve { &targets } else { &[] },
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let peel = [make_render(true, false), make_render(false, false)];
        let resolve = [make_render(true, true), make_render(false, true)];

        let shade_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shade"),
            bind_group_layouts: &[Some(&shade_layout)],
            immediate_size: 0,
        });
        let finish_pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("finish"),
            bind_group_layouts: &[Some(&finish_layout)],
            immediate_size: 0,
        });
        let make_finish = |capture: bool| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("finish"),
                layout: Some(&finish_pipeline_layout),
                module: &finish_module,
                entry_point: Some("finish"),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &[("CAPTURE", if capture { 1.0 } else { 0.0 })],
                    ..Default::default()
                },
                cache: None,
            })
        };
        let finish = [make_finish(false), make_finish(true)];
        // The lists need `primitive_index` (their tie-break) and as many storage buffers
        // per stage as the one-pass composite binds; without either, depth peeling.
        let storage_enough = device.limits().max_storage_buffers_per_shader_stage >= list::STORAGE_BUFFERS_PER_STAGE;
        if primitive_index && !storage_enough {
            tracing::warn!(
                "{}: {} storage buffers per shader stage, fragment lists need {}; depth peeling only",
                info.label(),
                device.limits().max_storage_buffers_per_shader_stage,
                list::STORAGE_BUFFERS_PER_STAGE
            );
        }
        let lists = (primitive_index && storage_enough)
            .then(|| list::ListPipelines::new(&device, &frame_layout, &vertex_layout, primitive));
        let one_pass_layout = lists.as_ref().map(|l| {
            let storage = wgpu::BufferBindingType::Storage { read_only: false };
            let group = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("one-pass composite"),
                entries: &[
                    buffer_entry(0, comp, uniform),
                    buffer_entry(1, comp, wgpu::BufferBindingType::Storage { read_only: true }),
                    buffer_entry(2, comp, uniform),
                    buffer_entry(3, comp, storage),
                    buffer_entry(4, comp, storage),
                ],
            });
            let pipeline = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("one-pass composite"),
                bind_group_layouts: &[Some(&group), Some(&l.layout)],
                immediate_size: 0,
            });
            (group, pipeline)
        });
        let limits = device.limits();
        let pool_bound = FRAGMENT_POOL_BYTES
            .min(limits.max_storage_buffer_binding_size)
            .min(limits.max_buffer_size)
            / NODE_BYTES;
        let slot_bound = (FRAGMENT_POOL_BYTES / SLOT_BYTES)
            .min(limits.max_storage_buffer_binding_size.min(limits.max_buffer_size) / list::SLOT_ARRAY_BYTES);

        Ok(GpuRenderer {
            adapter: info,
            device,
            queue,
            timestamps,
            lost,
            frame_layout,
            layer_layout,
            shade_layout,
            finish_layout,
            shade_pipeline_layout,
            one_pass_layout,
            peel,
            resolve,
            shade: Mutex::new(Vec::new()),
            finish,
            geometry: Mutex::new(Vec::new()),
            lists,
            pool: Mutex::new(None),
            pool_bound,
            slots: Mutex::new(None),
            slot_bound,
            slots_per_pixel: AtomicU32::new(SLOTS_PER_PIXEL),
            slot_hints: Mutex::new(Default::default()),
        })
    }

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

    /// The shade pipeline of `plan`, compiled on first use and cached by structure (the
    /// least recently used of more than `SHADE_CACHE` variants is dropped). A variant
    /// that fails to compile is an error and is not cached.
    fn shade_pipeline(
        &self,
        plan: &EffectPlan,
        pass: ShadePass,
        scene: SceneConstants,
    ) -> Result<wgpu::ComputePipeline> {
        // The background's entry point runs no plan code, reads no scene constant and
        // writes no f32 composite (only the background's value), so one pipeline serves
        // every plan, scene and capture.
        let (plan_key, pass, scene) = match pass {
            ShadePass::OnePass {
                background: true,
                slots,
                ..
            } => (
                String::new(),
                ShadePass::OnePass {
                    keep_f32: false,
                    slots,
                    background: true,
                },
                SceneConstants::NONE,
            ),
            _ => (plan.key(), pass, scene),
        };
        let key: ShadeKey = (plan_key, pass, scene);
        let mut cache = self.shade.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(pos) = cache.iter().position(|(k, _)| *k == key) {
            let entry = cache.remove(pos);
            let p = entry.1.clone();
            cache.push(entry);
            return Ok(p);
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (source, layout, entry, constants) = match pass {
            ShadePass::Layer { capture } => (
                shader::shade_source(plan, capture),
                &self.shade_pipeline_layout,
                "shade_layer",
                Vec::from(scene.sample()),
            ),
            ShadePass::OnePass {
                keep_f32,
                slots,
                background,
            } => {
                let Some((_, layout)) = &self.one_pass_layout else {
                    return Err(RenderError::Gpu("the one-pass composite needs fragment lists".into()));
                };
                (
                    shader::one_pass_source(plan, slots),
                    layout,
                    if background {
                        "background_value"
                    } else {
                        "composite_pixels"
                    },
                    [("CAPTURE", if keep_f32 { 1.0 } else { 0.0 })]
                        .into_iter()
                        .chain(scene.sample())
                        .collect(),
                )
            }
        };
        let module = self.device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("shade (generated)"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let pipeline = self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(layout),
            module: &module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            },
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(RenderError::Gpu(format!("compiling the shade pass for {}: {e}", key.0)));
        }
        if cache.len() >= SHADE_CACHE {
            cache.remove(0);
        }
        cache.push((key, pipeline.clone()));
        Ok(pipeline)
    }

    fn geometry(&self, scene: &Scene) -> Result<(Arc<GpuGeometry>, bool)> {
        let key = scene.model.content_hash.clone();
        let mut cache = self.geometry.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(pos) = cache.iter().position(|(k, _)| *k == key) {
            let entry = cache.remove(pos);
            let g = entry.1.clone();
            cache.push(entry);
            return Ok((g, true));
        }
        let mut vertices: Vec<Vertex> = Vec::with_capacity(scene.model.vertex_count());
        let mut indices: Vec<u32> = Vec::with_capacity(scene.model.triangle_count() * 3);
        let mut ranges = Vec::with_capacity(scene.model.meshes.len());
        for mesh in &scene.model.meshes {
            let base = vertices.len() as i32;
            let first = indices.len() as u32;
            vertices.extend(mesh.positions.iter().zip(&mesh.normals).map(|(p, n)| Vertex {
                position: *p,
                normal: *n,
                uv: [0.0; 2],
            }));
            indices.extend(mesh.triangles.iter().flatten());
            ranges.push((first, indices.len() as u32 - first, base));
        }
        let limits = self.device.limits();
        let vbytes = (vertices.len() * std::mem::size_of::<Vertex>()) as u64;
        let ibytes = (indices.len() * 4) as u64;
        if vbytes.max(ibytes) > limits.max_buffer_size {
            return Err(RenderError::Limit(format!(
                "{} needs a {} byte vertex buffer; this adapter allows {}",
                scene.model.source,
                vbytes.max(ibytes),
                limits.max_buffer_size
            )));
        }
        let make = |label, bytes: &[u8], usage| {
            let buffer = self.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: (bytes.len() as u64).max(4).next_multiple_of(4),
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.queue.write_buffer(&buffer, 0, bytes);
            buffer
        };
        let g = Arc::new(GpuGeometry {
            vertices: make("vertices", bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX),
            indices: make("indices", bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX),
            ranges,
        });
        if cache.len() >= GEOMETRY_CACHE {
            cache.remove(0);
        }
        cache.push((key, g.clone()));
        Ok((g, false))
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
        let buffer = |label, size: u64, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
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

    /// Fragment lists where the spec allows them and they fit, else depth peeling.
    fn render_with_strategy(&self, scene: &Scene, capture: Capture) -> Result<GpuImage> {
        let requested = scene.spec.layers.strategy;
        let mut note = None;
        if requested != LayerStrategy::DepthPeeling {
            let outcome = if self.lists.is_none() {
                Err(ListsUnfit::NoPrimitiveIndex {
                    adapter: self.adapter.label(),
                })
            } else {
                self.render_with_lists(scene, capture)?
            };
            match outcome {
                Ok(img) => return Ok(img),
                Err(why) if requested == LayerStrategy::Auto => {
                    tracing::debug!("depth peeling instead of fragment lists: {why}");
                    note = Some(why.to_string());
                }
                Err(why) => {
                    return Err(RenderError::Limit(format!(
                        "fragment lists: {why}; set layers.strategy to \"depth-peeling\" or \"auto\""
                    )));
                }
            }
        }
        match self.render_layers(scene, capture, None)? {
            Layered::Done(mut img) => {
                img.path_reason = if requested == LayerStrategy::DepthPeeling {
                    "depth peeling (layers.strategy) forms one image per layer".into()
                } else {
                    "depth peeling (fragment lists do not fit: see strategy_note) forms one image per layer".into()
                };
                img.strategy_note = note;
                Ok(*img)
            }
            Layered::Overflow(_) => unreachable!("depth peeling has no lists to overflow"),
        }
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

    /// Renders with fragment lists, growing the pool once to what the scene offered;
    /// `Ok(Err(why))` when the scene does not fit their bounds. The one-pass path first
    /// tries the pixels' slots.
    fn render_with_lists(&self, scene: &Scene, capture: Capture) -> Result<std::result::Result<GpuImage, ListsUnfit>> {
        let (path, reason) = Self::lists_path(scene, capture);
        let in_slots = match path {
            RenderPath::OnePass => self.render_in_slots(scene, capture)?,
            RenderPath::PerLayer => None,
        };
        let mut img = match in_slots {
            Some(img) => Ok(img),
            None => self.render_into_pool(scene, capture, path)?,
        };
        if let Ok(img) = &mut img {
            img.path_reason = reason;
        }
        Ok(img)
    }

    /// The one-pass path in slots: as many per pixel as this model at this size needed
    /// last time (at first [`SLOTS_PER_PIXEL`]), and once more with as many as its
    /// deepest pixel turned out to need. `None` where that is more than
    /// [`list::MAX_SLOTS_PER_PIXEL`] or than the memory bound holds: then the lists.
    fn render_in_slots(&self, scene: &Scene, capture: Capture) -> Result<Option<GpuImage>> {
        let pixels = scene.width() as u64 * scene.height() as u64;
        let fits = self.slots_that_fit(pixels);
        let key = (scene.model.content_hash.clone(), scene.width(), scene.height());
        let first = self.slots_per_pixel.load(Ordering::Relaxed);
        // A slot packs the mesh above the primitive (list_nodes.wgsl).
        let packs = scene.model.meshes.len() + scene.labels.len() <= list::SLOT_MESHES
            && scene
                .model
                .meshes
                .iter()
                .all(|m| m.triangles.len() < list::SLOT_PRIMITIVES);
        if first == 0 || !packs {
            return Ok(None);
        }
        let hint = self
            .slot_hints
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .get(&key)
            .copied();
        let mut want = match hint {
            // This model at this size was too deep for them.
            Some(0) => 0,
            Some(slots) => slots,
            None => list::slots_for(first),
        }
        .min(fits);
        for _attempt in 0..2 {
            if want == 0 {
                return Ok(None);
            }
            let slots = self.take_slots(pixels * want as u64);
            // Nothing goes to the pool; it is bound only because the layout has it.
            let pool = Self::take_kept(&self.device, &self.pool, "fragment pool", 1, NODE_BYTES);
            let memory = list::ListMemory {
                pool: &pool,
                slots: Some((&slots, want)),
            };
            let outcome = self.render_one_pass(scene, capture, &memory);
            Self::keep_larger(&self.pool, pool);
            self.keep_slots(slots);
            let needed = match outcome? {
                Layered::Done(img) => {
                    self.remember_slots(key, want);
                    return Ok(Some(*img));
                }
                Layered::Overflow(summary) => summary.longest,
            };
            // More slots than any pixel needs (a hint from another view) cost only memory.
            let next = match list::slots_for(needed) {
                n if n > fits => 0,
                n => n,
            };
            self.remember_slots(key.clone(), next);
            tracing::debug!("{want} fragment slots per pixel were too few ({needed} needed); trying {next}");
            want = next;
        }
        Ok(None)
    }

    /// The kept slots if they hold `capacity`, else new ones of that size.
    fn take_slots(&self, capacity: u64) -> list::Slots {
        let mut kept = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        match kept.take() {
            Some(s) if s.capacity >= capacity => s,
            _ => list::Slots::new(&self.device, capacity),
        }
    }

    /// Keeps the larger of `slots` and the slots kept now.
    fn keep_slots(&self, slots: list::Slots) {
        let mut kept = self.slots.lock().unwrap_or_else(PoisonError::into_inner);
        if kept.as_ref().is_none_or(|s| s.capacity < slots.capacity) {
            *kept = Some(slots);
        }
    }

    /// Slots per pixel that served a model at a size (0: too many, use the lists).
    fn remember_slots(&self, key: (String, u32, u32), slots: u32) {
        let mut hints = self.slot_hints.lock().unwrap_or_else(PoisonError::into_inner);
        // A bounded memory: models × sizes is small, but a server runs for weeks.
        if hints.len() >= SLOT_HINTS && !hints.contains_key(&key) {
            hints.clear();
        }
        hints.insert(key, slots);
    }

    /// Renders with every fragment in the pool's lists, growing the pool once to what the
    /// scene offered.
    fn render_into_pool(
        &self,
        scene: &Scene,
        capture: Capture,
        path: RenderPath,
    ) -> Result<std::result::Result<GpuImage, ListsUnfit>> {
        let pixels = scene.width() as u64 * scene.height() as u64;
        // A new pool's first guess: four fragments per pixel.
        let mut want = (pixels * 4).min(self.pool_bound);
        for _attempt in 0..2 {
            let pool = Self::take_kept(&self.device, &self.pool, "fragment pool", want, NODE_BYTES);
            let memory = list::ListMemory {
                pool: &pool,
                slots: None,
            };
            let outcome = match path {
                RenderPath::OnePass => self.render_one_pass(scene, capture, &memory),
                RenderPath::PerLayer => self.render_layers(scene, capture, Some(&memory)),
            };
            let held = pool.nodes;
            Self::keep_larger(&self.pool, pool);
            let summary = match outcome? {
                Layered::Done(img) => return Ok(Ok(*img)),
                Layered::Overflow(summary) => summary,
            };
            if summary.overflowed > 0 {
                return Ok(Err(ListsUnfit::TooDeep {
                    pixels: summary.overflowed,
                    longest: summary.longest,
                }));
            }
            let offered = summary.offered as u64;
            if offered > self.pool_bound {
                return Ok(Err(ListsUnfit::PoolTooSmall {
                    offered,
                    bound: self.pool_bound,
                    mib: (self.pool_bound * NODE_BYTES) >> 20,
                }));
            }
            tracing::debug!("fragment pool of {held} nodes overflowed ({offered} fragments); growing it");
            want = offered.next_power_of_two().min(self.pool_bound);
        }
        Ok(Err(ListsUnfit::OverflowedAgain))
    }

    /// The buffer kept in `kept` if it holds `nodes`, else a new one of that size.
    fn take_kept(
        device: &wgpu::Device,
        kept: &Mutex<Option<list::Pool>>,
        label: &str,
        nodes: u64,
        node_bytes: u64,
    ) -> list::Pool {
        let mut slot = kept.lock().unwrap_or_else(PoisonError::into_inner);
        match slot.take() {
            Some(p) if p.nodes >= nodes => p,
            _ => list::Pool::new(device, label, nodes, node_bytes),
        }
    }

    /// Keeps the larger of `buffer` and the one kept now.
    fn keep_larger(kept: &Mutex<Option<list::Pool>>, buffer: list::Pool) {
        let mut slot = kept.lock().unwrap_or_else(PoisonError::into_inner);
        if slot.as_ref().is_none_or(|p| p.nodes < buffer.nodes) {
            *slot = Some(buffer);
        }
    }

    /// Errors for a size beyond this adapter's textures or storage bindings.
    fn check_size(&self, w: u32, h: u32) -> Result<()> {
        let limits = self.device.limits();
        if w.max(h) > limits.max_texture_dimension_2d {
            return Err(RenderError::Limit(format!(
                "{w}×{h} exceeds this adapter's largest texture side ({})",
                limits.max_texture_dimension_2d
            )));
        }
        let accum_bytes = w as u64 * h as u64 * 16;
        if accum_bytes > limits.max_storage_buffer_binding_size {
            return Err(RenderError::Limit(format!(
                "{w}×{h} needs {accum_bytes} bytes of accumulation buffer; this adapter binds at most {}",
                limits.max_storage_buffer_binding_size
            )));
        }
        Ok(())
    }

    /// The one-pass path: the fragment lists' geometry pass, then one compute pass that
    /// sorts, groups, shades and composites each pixel in registers (onepass.wgsl); one
    /// submission and one wait, with the composite and the lists' summary read back (and
    /// with slots, the tiles without fragments, which the host fills with the background).
    fn render_one_pass(&self, scene: &Scene, capture: Capture, memory: &list::ListMemory<'_>) -> Result<Layered> {
        let (w, h) = (scene.width(), scene.height());
        self.check_size(w, h)?;
        let mut timings = StageTimings::default();
        let upload_start = Instant::now();
        let (geometry, cached) = self.geometry(scene)?;
        let f = Frame::new(self, scene, &geometry, capture, Some(memory), RenderPath::OnePass)?;
        timings.upload_ms = if cached {
            0.0
        } else {
            upload_start.elapsed().as_secs_f64() * 1e3
        };
        let lists = f.lists.as_ref().expect("a one-pass frame has lists");
        let mut gpu = GpuStageTimes::default();
        let start = Instant::now();
        let mut encoder = f.encoder();
        f.collect(&mut encoder);
        let (rgba8, f32s) = f.copy_composite(&mut encoder);
        let mut extra = vec![lists.summary_buffer(), &rgba8];
        extra.extend(f32s.as_ref());
        extra.extend(lists.empty_tiles_buffer());
        // With slots, the tiles are listed in a pass of their own (timed as the sort).
        let stages: &[Stage] = if lists.tile_dispatches().is_some() {
            &[Stage::Collect, Stage::Sort, Stage::OnePass]
        } else {
            &[Stage::Collect, Stage::OnePass]
        };
        f.submit(encoder, stages, &extra, &mut gpu)?;
        timings.geometry_passes = 1;
        timings.layers_ms = start.elapsed().as_secs_f64() * 1e3;
        let summary = lists.read_summary()?;
        if summary.offered as u64 > memory.pool.nodes || summary.overflowed > 0 || summary.beyond_slots > 0 {
            return Ok(Layered::Overflow(summary));
        }
        let readback_start = Instant::now();
        let (mut composite_rgba8, mut composite) = read_composite(&rgba8, f32s.as_ref())?;
        lists.fill_empty_tiles(&mut composite_rgba8, composite.as_deref_mut())?;
        timings.readback_ms = readback_start.elapsed().as_secs_f64() * 1e3;
        timings.gpu = self.timestamps.then_some(gpu);
        let budget = scene.layer_budget();
        Ok(Layered::Done(Box::new(GpuImage {
            width: w,
            height: h,
            composite_rgba8,
            composite,
            stack: None,
            stats: LayerStats {
                budget,
                rendered: summary.layers.min(budget),
                complete: summary.layers <= budget,
                needed: Some(summary.layers),
            },
            timings,
            strategy: LayerStrategy::FragmentList,
            strategy_note: None,
            path: RenderPath::OnePass,
            path_reason: String::new(),
            lists: Some(summary),
        })))
    }

    /// Forms, shades and composites the layers one by one, from fragment lists in `pool`
    /// or, without one, by depth peeling.
    fn render_layers(&self, scene: &Scene, capture: Capture, memory: Option<&list::ListMemory<'_>>) -> Result<Layered> {
        let (w, h) = (scene.width(), scene.height());
        self.check_size(w, h)?;
        let mut timings = StageTimings::default();
        let upload_start = Instant::now();
        let (geometry, cached) = self.geometry(scene)?;
        let f = Frame::new(self, scene, &geometry, capture, memory, RenderPath::PerLayer)?;
        // Nothing runs until the first submission; this is the staging of buffers.
        timings.upload_ms = if cached {
            0.0
        } else {
            upload_start.elapsed().as_secs_f64() * 1e3
        };
        let budget = scene.layer_budget();
        let mut gpu = GpuStageTimes::default();

        let layers_start = Instant::now();
        // Fragment lists know every pixel's layer count after their sort.
        let mut list_summary = None;
        if let (Some(lists), Some(memory)) = (&f.lists, memory) {
            let mut encoder = f.encoder();
            f.collect(&mut encoder);
            f.submit(
                encoder,
                &[Stage::Collect, Stage::Sort],
                &[lists.summary_buffer()],
                &mut gpu,
            )?;
            timings.geometry_passes += 1;
            let summary = lists.read_summary()?;
            if summary.offered as u64 > memory.pool.nodes || summary.overflowed > 0 {
                return Ok(Layered::Overflow(summary));
            }
            list_summary = Some(summary);
        }
        let peel_passes = if list_summary.is_some() { 0 } else { 1 };
        // Whether layer k exists: from the lists, or from the occlusion count of its peel.
        let exists = |k: u32, fragments: u64| match list_summary {
            Some(s) => k < s.layers,
            None => fragments > 0,
        };
        let mut capture_ms = 0.0;
        let mut layers = Vec::new();
        let mut encoder = f.encoder();
        encoder.clear_buffer(&f.accum, 0, None);
        if let Some(lists) = &f.lists {
            lists.set_layers(&self.queue, 0, 0);
        }
        f.peel(&mut encoder, 0);
        let mut next_exists = exists(0, f.submit(encoder, &[Stage::Peel], &[], &mut gpu)?);
        timings.geometry_passes += peel_passes;
        // Invariant at the top of the loop: layer `rendered` has been peeled, and
        // `next_exists` says whether it has any sample.
        let mut rendered = 0u32;
        // Bytes one captured layer takes in host memory (depth, mesh, normal, colour).
        let layer_bytes = f.pixels * (4 + 4 + 12 + 16);
        while next_exists && rendered < budget {
            let k = rendered;
            if capture.layers && (k as u64 + 1) * layer_bytes > MAX_STACK_BYTES {
                return Err(RenderError::Limit(format!(
                    "capturing more than {k} layers of {w}×{h} exceeds {} GiB; lower `size` or `layers.max`",
                    MAX_STACK_BYTES >> 30
                )));
            }
            let mut encoder = f.encoder();
            if let Some(lists) = &f.lists {
                lists.set_layers(&self.queue, k, k + 1);
            }
            f.resolve(&mut encoder, k);
            f.peel(&mut encoder, k + 1);
            f.shade(&mut encoder, k);
            f.copy_layer(&mut encoder, k);
            let stages = [Stage::Resolve, Stage::Peel, Stage::Shade];
            next_exists = exists(k + 1, f.submit(encoder, &stages, &f.capture_buffers(), &mut gpu)?);
            timings.geometry_passes += 2 * peel_passes;
            let start = Instant::now();
            layers.extend(f.read_layer()?);
            capture_ms += start.elapsed().as_secs_f64() * 1e3;
            rendered += 1;
        }
        let complete = !next_exists;
        let mut needed = complete.then_some(rendered);
        if let Some(s) = list_summary {
            // Exact and free: the sort counted every pixel's layers.
            needed = Some(s.layers);
        } else if !complete && scene.spec.layers.measure_depth_complexity {
            // Keep peeling depth only; layer `k` is known to be non-empty.
            let mut k = rendered;
            needed = loop {
                if k + 1 >= MEASURE_LIMIT {
                    tracing::warn!("depth complexity exceeds {MEASURE_LIMIT} layers; not measured further");
                    break None;
                }
                let mut encoder = f.encoder();
                f.peel(&mut encoder, k + 1);
                timings.geometry_passes += 1;
                if f.submit(encoder, &[Stage::Peel], &[], &mut gpu)? == 0 {
                    break Some(k + 1);
                }
                k += 1;
            };
        }
        timings.layers_ms = layers_start.elapsed().as_secs_f64() * 1e3 - capture_ms;
        timings.capture_ms = capture_ms;

        let finish_start = Instant::now();
        let mut encoder = f.encoder();
        f.finish(&mut encoder);
        f.submit(encoder, &[Stage::Finish], &[], &mut gpu)?;
        timings.finish_ms = finish_start.elapsed().as_secs_f64() * 1e3;
        // A submission of its own, so that the copy to the host is timed by itself.
        let readback_start = Instant::now();
        let mut encoder = f.encoder();
        let (rgba8, f32s) = f.copy_composite(&mut encoder);
        let mut extra = vec![&rgba8];
        extra.extend(f32s.as_ref());
        f.submit(encoder, &[], &extra, &mut gpu)?;
        let (composite_rgba8, composite) = read_composite(&rgba8, f32s.as_ref())?;
        timings.readback_ms = readback_start.elapsed().as_secs_f64() * 1e3;
        timings.gpu = self.timestamps.then_some(gpu);

        Ok(Layered::Done(Box::new(GpuImage {
            width: w,
            height: h,
            composite_rgba8,
            composite,
            stack: capture.layers.then_some(LayerStack {
                width: w,
                height: h,
                layers,
            }),
            stats: LayerStats {
                budget,
                rendered,
                complete,
                needed,
            },
            timings,
            strategy: if list_summary.is_some() {
                LayerStrategy::FragmentList
            } else {
                LayerStrategy::DepthPeeling
            },
            strategy_note: None,
            path: RenderPath::PerLayer,
            path_reason: String::new(),
            lists: list_summary,
        })))
    }
}

/// The mapped composite buffers, read: RGBA8, and the f32 composite where it was kept.
fn read_composite(rgba8: &wgpu::Buffer, f32s: Option<&wgpu::Buffer>) -> Result<(Vec<u8>, Option<Vec<[f32; 4]>>)> {
    let composite = match f32s {
        Some(b) => Some(bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(&read_buffer(b)?)),
        None => None,
    };
    Ok((read_buffer(rgba8)?, composite))
}

/// A render's outcome: the image, or the lists' summary when they overflowed.
enum Layered {
    Done(Box<GpuImage>),
    Overflow(ListSummary),
}

// The render worker shares one renderer between threads.
const _: () = {
    const fn is_send_sync<T: Send + Sync>() {}
    is_send_sync::<GpuRenderer>()
};

/// Why a scene cannot be rendered with fragment lists (then `auto` peels instead, and
/// says why in the manifest).
#[derive(Debug, thiserror::Error)]
enum ListsUnfit {
    #[error("{adapter} lacks primitive_index, which fragment lists need to break ties as peeling does")]
    NoPrimitiveIndex { adapter: String },
    #[error("{pixels} pixels have more than {MAX_FRAGMENTS_PER_PIXEL} fragments (the most: {longest})")]
    TooDeep { pixels: u32, longest: u32 },
    #[error("the scene has {offered} fragments; the pool holds at most {bound} ({mib} MiB)")]
    PoolTooSmall { offered: u64, bound: u64, mib: u64 },
    #[error("the fragment pool overflowed again after growing to the scene's size")]
    OverflowedAgain,
}
