//! The GPU renderer: depth peeling on wgpu, headless.
//!
//! Per layer k, one submission runs: resolve(k) → peel(k+1) → shade(k) [→ capture(k)],
//! then the host reads peel(k+1)'s occlusion count and stops when it is zero or the
//! budget is spent. Peeling k+1 before shading k means the next sample's depth is
//! known while layer k is shaded (the thesis's "two layers per iteration", needed by
//! depth cues), and it tells for free whether the budget cut anything off.

mod adapter;
mod readback;

use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use bytemuck::{Pod, Zeroable};
use glam::{DMat3, DMat4};
use serde::Serialize;

pub use adapter::{AdapterChoice, AdapterSummary, list_adapters};

use crate::error::{RenderError, Result};
use crate::layers::{DEPTH_MERGE_EPSILON, Layer, LayerStack, LayerStats};
use crate::reference::VANISHED_NORMAL_LEN2;
use crate::scene::Scene;
use crate::spec::{MAX_LIGHTS, Projection, ShadingModel};
use readback::{TextureReadback, map_all, read_buffer};

const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const NORMAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
const MESH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
const LAYER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;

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
    /// Background blend, quantisation and composite readback.
    pub finish_ms: f64,
    /// Copying and unpadding captured layers (0 without capture).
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
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct FrameUniform {
    model_view: [[f32; 4]; 4],
    normal_matrix: [[f32; 4]; 4],
    projection: [[f32; 4]; 4],
    near: f32,
    far: f32,
    eps: f32,
    vanished_normal_len2: f32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct LightUniform {
    direction: [f32; 4],
    radiance: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct ShadeUniform {
    width: u32,
    height: u32,
    light_count: u32,
    perspective: u32,
    ambient: f32,
    diffuse: f32,
    specular: f32,
    shininess: f32,
    near: f32,
    far: f32,
    half_extent: [f32; 2],
    lights: [LightUniform; MAX_LIGHTS],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct FinishUniform {
    width: u32,
    height: u32,
    pad: [u32; 2],
    background: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct MaterialUniform {
    colour: [f32; 4],
    extra: [f32; 4],
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct Vertex {
    position: [f32; 3],
    normal: [f32; 3],
}

/// A model's vertices and indices on the GPU, shared by every scene of that model.
struct GpuGeometry {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    /// Per mesh: first index, index count, base vertex.
    ranges: Vec<(u32, u32, i32)>,
}

/// Shader variant of the shade pass: what the scene enables decides what is compiled.
#[derive(Clone, Copy, Debug, Hash, PartialEq, Eq)]
struct ShadeKey {
    shading: ShadingModel,
    capture: bool,
}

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
    shade_module: wgpu::ShaderModule,
    shade_pipeline_layout: wgpu::PipelineLayout,
    peel: [wgpu::RenderPipeline; 2],
    resolve: [wgpu::RenderPipeline; 2],
    shade: Mutex<HashMap<ShadeKey, wgpu::ComputePipeline>>,
    finish: [wgpu::ComputePipeline; 2],
    geometry: Mutex<Vec<(String, Arc<GpuGeometry>)>>,
}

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

fn buffer_entry(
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

fn mat(m: DMat4) -> [[f32; 4]; 4] {
    m.as_mat4().to_cols_array_2d()
}

impl GpuRenderer {
    /// Opens the adapter `choice` selects and compiles the fixed pipelines.
    pub fn new(choice: &AdapterChoice) -> Result<GpuRenderer> {
        let (_instance, adapter) = adapter::choose(choice)?;
        let info = AdapterSummary::from_info(&adapter.get_info());
        let timestamps = adapter.features().contains(wgpu::Features::TIMESTAMP_QUERY);
        let required_features = if timestamps {
            wgpu::Features::TIMESTAMP_QUERY
        } else {
            wgpu::Features::empty()
        };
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
                wgpu::BindGroupLayoutEntry {
                    binding: 6,
                    visibility: comp,
                    ty: wgpu::BindingType::StorageTexture {
                        access: wgpu::StorageTextureAccess::WriteOnly,
                        format: LAYER_FORMAT,
                        view_dimension: wgpu::TextureViewDimension::D2,
                    },
                    count: None,
                },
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
            source: wgpu::ShaderSource::Wgsl(include_str!("peel.wgsl").into()),
        });
        let shade_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("shade.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("shade.wgsl").into()),
        });
        let finish_module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("finish.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("finish.wgsl").into()),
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
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3],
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
            let constants = [("FIRST_LAYER", if first { 1.0 } else { 0.0 })];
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
            shade_module,
            shade_pipeline_layout,
            peel,
            resolve,
            shade: Mutex::new(HashMap::new()),
            finish,
            geometry: Mutex::new(Vec::new()),
        })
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
        self.shade.lock().expect("pipeline cache poisoned").len()
    }

    fn shade_pipeline(&self, key: ShadeKey) -> wgpu::ComputePipeline {
        let mut cache = self.shade.lock().expect("pipeline cache poisoned");
        cache
            .entry(key)
            .or_insert_with(|| {
                let shading = match key.shading {
                    ShadingModel::Unlit => 0.0,
                    ShadingModel::Lambert => 1.0,
                    ShadingModel::Phong => 2.0,
                };
                self.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some("shade"),
                    layout: Some(&self.shade_pipeline_layout),
                    module: &self.shade_module,
                    entry_point: Some("shade_layer"),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &[("SHADING", shading), ("CAPTURE", if key.capture { 1.0 } else { 0.0 })],
                        ..Default::default()
                    },
                    cache: None,
                })
            })
            .clone()
    }

    fn geometry(&self, scene: &Scene) -> Result<(Arc<GpuGeometry>, bool)> {
        let key = scene.model.content_hash.clone();
        let mut cache = self.geometry.lock().expect("geometry cache poisoned");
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

    /// Renders `scene` by depth peeling.
    pub fn render(&self, scene: &Scene, capture: Capture) -> Result<GpuImage> {
        if self.lost.load(Ordering::SeqCst) {
            return Err(RenderError::Gpu("the GPU device was lost; restart the renderer".into()));
        }
        let validation = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let oom = self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let result = self.render_inner(scene, capture);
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

    fn render_inner(&self, scene: &Scene, capture: Capture) -> Result<GpuImage> {
        let device = &self.device;
        let (w, h) = (scene.width(), scene.height());
        let pixels = w as u64 * h as u64;
        let limits = device.limits();
        if w.max(h) > limits.max_texture_dimension_2d {
            return Err(RenderError::Limit(format!(
                "{w}×{h} exceeds this adapter's largest texture side ({})",
                limits.max_texture_dimension_2d
            )));
        }
        if pixels * 16 > limits.max_storage_buffer_binding_size {
            return Err(RenderError::Limit(format!(
                "{w}×{h} needs {} bytes of accumulation buffer; this adapter binds at most {}",
                pixels * 16,
                limits.max_storage_buffer_binding_size
            )));
        }
        let mut timings = StageTimings::default();
        let upload_start = Instant::now();
        let (geometry, cached) = self.geometry(scene)?;
        let budget = scene.layer_budget();

        // ---- per-render resources ----
        let cam = &scene.camera;
        let mv = cam.model_view();
        let normal_matrix = DMat4::from_mat3(DMat3::from_mat4(mv).inverse().transpose());
        let frame = FrameUniform {
            model_view: mat(mv),
            normal_matrix: mat(normal_matrix),
            projection: mat(cam.projection_matrix),
            near: cam.near as f32,
            far: cam.far as f32,
            eps: DEPTH_MERGE_EPSILON,
            vanished_normal_len2: VANISHED_NORMAL_LEN2 as f32,
        };
        let mut lights = [LightUniform::zeroed(); MAX_LIGHTS];
        for (slot, l) in lights.iter_mut().zip(&scene.lights) {
            slot.direction = [l.direction[0] as f32, l.direction[1] as f32, l.direction[2] as f32, 0.0];
            slot.radiance = [l.radiance[0] as f32, l.radiance[1] as f32, l.radiance[2] as f32, 0.0];
        }
        let s = &scene.shading;
        let shade_uniform = ShadeUniform {
            width: w,
            height: h,
            light_count: scene.lights.len() as u32,
            perspective: (cam.projection == Projection::Perspective) as u32,
            ambient: s.ambient as f32,
            diffuse: s.diffuse as f32,
            specular: s.specular as f32,
            shininess: s.shininess as f32,
            near: cam.near as f32,
            far: cam.far as f32,
            half_extent: [cam.half_extent[0] as f32, cam.half_extent[1] as f32],
            lights,
        };
        let finish_uniform = FinishUniform {
            width: w,
            height: h,
            pad: [0; 2],
            background: scene.background.map(|v| v as f32),
        };
        let materials: Vec<MaterialUniform> = scene
            .materials
            .iter()
            .map(|m| MaterialUniform {
                colour: [
                    m.colour[0] as f32,
                    m.colour[1] as f32,
                    m.colour[2] as f32,
                    m.opacity as f32,
                ],
                extra: [m.importance as f32, 0.0, 0.0, 0.0],
            })
            .collect();
        let uniform = |label, bytes: &[u8], usage: wgpu::BufferUsages| {
            let b = device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: bytes.len() as u64,
                usage: usage | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            self.queue.write_buffer(&b, 0, bytes);
            b
        };
        let frame_buf = uniform("frame", bytemuck::bytes_of(&frame), wgpu::BufferUsages::UNIFORM);
        let shade_buf = uniform(
            "shade params",
            bytemuck::bytes_of(&shade_uniform),
            wgpu::BufferUsages::UNIFORM,
        );
        let finish_buf = uniform(
            "finish params",
            bytemuck::bytes_of(&finish_uniform),
            wgpu::BufferUsages::UNIFORM,
        );
        let material_buf = uniform(
            "materials",
            bytemuck::cast_slice(&materials),
            wgpu::BufferUsages::STORAGE,
        );

        let size = wgpu::Extent3d {
            width: w,
            height: h,
            depth_or_array_layers: 1,
        };
        let texture = |label, format, usage| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        use wgpu::TextureUsages as U;
        let depth = [
            texture(
                "depth a",
                DEPTH_FORMAT,
                U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
            ),
            texture(
                "depth b",
                DEPTH_FORMAT,
                U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
            ),
        ];
        let priority = texture("priority", DEPTH_FORMAT, U::RENDER_ATTACHMENT);
        let g_normal = texture(
            "normal",
            NORMAL_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
        );
        let g_mesh = texture(
            "mesh",
            MESH_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
        );
        // Without capture the shader never stores to it; a 1×1 texture satisfies the layout.
        let layer_out = if capture.layers {
            texture("layer colour", LAYER_FORMAT, U::STORAGE_BINDING | U::COPY_SRC)
        } else {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some("layer colour (unused)"),
                size: wgpu::Extent3d {
                    width: 1,
                    height: 1,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: LAYER_FORMAT,
                usage: U::STORAGE_BINDING,
                view_formats: &[],
            })
        };
        let storage = |label, size: u64, extra: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | extra,
                mapped_at_creation: false,
            })
        };
        let accum = storage("accum", pixels * 16, wgpu::BufferUsages::COPY_DST);
        let out_rgba8 = storage("composite rgba8", pixels * 4, wgpu::BufferUsages::COPY_SRC);
        let out_f32 = storage(
            "composite f32",
            if capture.composite_f32 { pixels * 16 } else { 16 },
            wgpu::BufferUsages::COPY_SRC,
        );

        let view = |t: &wgpu::Texture| t.create_view(&Default::default());
        let depth_views = [view(&depth[0]), view(&depth[1])];
        let priority_view = view(&priority);
        let normal_view = view(&g_normal);
        let mesh_view = view(&g_mesh);
        let layer_out_view = view(&layer_out);

        // Index by k % 2: layer k is peeled into depth[k % 2]; its predecessor is the other.
        let frame_groups: Vec<wgpu::BindGroup> = (0..2)
            .map(|p| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("frame"),
                    layout: &self.frame_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: frame_buf.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::TextureView(&depth_views[1 - p]),
                        },
                    ],
                })
            })
            .collect();
        let layer_groups: Vec<wgpu::BindGroup> = (0..2)
            .map(|p| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("layer depth"),
                    layout: &self.layer_layout,
                    entries: &[wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&depth_views[p]),
                    }],
                })
            })
            .collect();
        let shade_groups: Vec<wgpu::BindGroup> = (0..2)
            .map(|p| {
                device.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("shade"),
                    layout: &self.shade_layout,
                    entries: &[
                        wgpu::BindGroupEntry {
                            binding: 0,
                            resource: shade_buf.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: material_buf.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 2,
                            resource: wgpu::BindingResource::TextureView(&depth_views[p]),
                        },
                        wgpu::BindGroupEntry {
                            binding: 3,
                            resource: wgpu::BindingResource::TextureView(&normal_view),
                        },
                        wgpu::BindGroupEntry {
                            binding: 4,
                            resource: wgpu::BindingResource::TextureView(&mesh_view),
                        },
                        wgpu::BindGroupEntry {
                            binding: 5,
                            resource: accum.as_entire_binding(),
                        },
                        wgpu::BindGroupEntry {
                            binding: 6,
                            resource: wgpu::BindingResource::TextureView(&layer_out_view),
                        },
                    ],
                })
            })
            .collect();
        let finish_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("finish"),
            layout: &self.finish_layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: finish_buf.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: accum.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: out_rgba8.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: out_f32.as_entire_binding(),
                },
            ],
        });
        let shade_pipeline = self.shade_pipeline(ShadeKey {
            shading: scene.shading.model,
            capture: capture.layers,
        });

        // Occlusion count of the latest peel pass, and timestamps of one iteration.
        let occlusion = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("layer fragments"),
            ty: wgpu::QueryType::Occlusion,
            count: 1,
        });
        const TS: u32 = 8; // peel, resolve, shade, finish: begin and end each
        let timestamps = self.timestamps.then(|| {
            device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage times"),
                ty: wgpu::QueryType::Timestamp,
                count: TS,
            })
        });
        // Each resolve destination must be 256-byte aligned: occlusion count at 0, then one
        // slot per stage holding its begin and end timestamps.
        const SLOT: u64 = wgpu::QUERY_RESOLVE_BUFFER_ALIGNMENT;
        let query_bytes = SLOT * (1 + TS as u64 / 2);
        let query_resolve = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("query resolve"),
            size: query_bytes,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let query_read = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("query read"),
            size: query_bytes,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let captures = capture.layers.then(|| {
            [
                TextureReadback::new(device, "depth readback", w, h, 4, wgpu::TextureAspect::DepthOnly),
                TextureReadback::new(device, "normal readback", w, h, 16, wgpu::TextureAspect::All),
                TextureReadback::new(device, "mesh readback", w, h, 4, wgpu::TextureAspect::All),
                TextureReadback::new(device, "colour readback", w, h, 16, wgpu::TextureAspect::All),
            ]
        });
        // Nothing is drawn until the queue runs; upload time is the staging writes above.
        timings.upload_ms = if cached {
            0.0
        } else {
            upload_start.elapsed().as_secs_f64() * 1e3
        };

        let draw = |pass: &mut wgpu::RenderPass<'_>| {
            pass.set_vertex_buffer(0, geometry.vertices.slice(..));
            pass.set_index_buffer(geometry.indices.slice(..), wgpu::IndexFormat::Uint32);
            for (mesh, _) in scene.visible_meshes() {
                let (first, count, base) = geometry.ranges[mesh];
                // The instance index carries the mesh id to the shader.
                pass.draw_indexed(first..first + count, base, mesh as u32..mesh as u32 + 1);
            }
        };
        let ts_writes = |begin: u32| timestamps.as_ref().map(|q| (q, begin, begin + 1));
        let peel_pass = |encoder: &mut wgpu::CommandEncoder, k: u32| {
            let p = (k % 2) as usize;
            let tw = ts_writes(0);
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("peel"),
                color_attachments: &[],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &depth_views[p],
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Store,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: tw.map(|(q, b, e)| wgpu::RenderPassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: Some(b),
                    end_of_pass_write_index: Some(e),
                }),
                occlusion_query_set: Some(&occlusion),
                multiview_mask: None,
            });
            pass.set_pipeline(&self.peel[(k > 0) as usize]);
            pass.set_bind_group(0, &frame_groups[p], &[]);
            pass.begin_occlusion_query(0);
            draw(&mut pass);
            pass.end_occlusion_query();
        };
        let resolve_pass = |encoder: &mut wgpu::CommandEncoder, k: u32| {
            let p = (k % 2) as usize;
            let tw = ts_writes(2);
            let clear = wgpu::Operations {
                load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                store: wgpu::StoreOp::Store,
            };
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("resolve"),
                color_attachments: &[
                    Some(wgpu::RenderPassColorAttachment {
                        view: &normal_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: clear,
                    }),
                    Some(wgpu::RenderPassColorAttachment {
                        view: &mesh_view,
                        depth_slice: None,
                        resolve_target: None,
                        ops: clear,
                    }),
                ],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &priority_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: tw.map(|(q, b, e)| wgpu::RenderPassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: Some(b),
                    end_of_pass_write_index: Some(e),
                }),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.resolve[(k > 0) as usize]);
            pass.set_bind_group(0, &frame_groups[p], &[]);
            pass.set_bind_group(1, &layer_groups[p], &[]);
            draw(&mut pass);
        };
        let groups = (w.div_ceil(8), h.div_ceil(8));
        let shade_pass = |encoder: &mut wgpu::CommandEncoder, k: u32| {
            let tw = ts_writes(4);
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("shade"),
                timestamp_writes: tw.map(|(q, b, e)| wgpu::ComputePassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: Some(b),
                    end_of_pass_write_index: Some(e),
                }),
            });
            pass.set_pipeline(&shade_pipeline);
            pass.set_bind_group(0, &shade_groups[(k % 2) as usize], &[]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        };
        let resolve_queries = |encoder: &mut wgpu::CommandEncoder, ran: &[bool; 4]| {
            encoder.resolve_query_set(&occlusion, 0..1, &query_resolve, 0);
            if let Some(q) = &timestamps {
                for (stage, ran) in ran.iter().enumerate() {
                    if *ran {
                        let b = 2 * stage as u32;
                        encoder.resolve_query_set(q, b..b + 2, &query_resolve, SLOT * (1 + stage as u64));
                    }
                }
            }
            encoder.copy_buffer_to_buffer(&query_resolve, 0, &query_read, 0, query_bytes);
        };
        let period = self.queue.get_timestamp_period() as f64;
        let mut gpu_times = GpuStageTimes::default();
        let read_queries = |ran: &[bool; 4], gpu_times: &mut GpuStageTimes, extra: &[&wgpu::Buffer]| -> Result<u64> {
            let mut all = vec![&query_read];
            all.extend_from_slice(extra);
            map_all(device, &all)?;
            let bytes = read_buffer(&query_read)?;
            let q: &[u64] = bytemuck::cast_slice(&bytes);
            if timestamps.is_some() {
                let slot = (SLOT / 8) as usize;
                let ms = |stage: usize| {
                    let b = slot * (1 + stage);
                    q[b + 1].saturating_sub(q[b]) as f64 * period / 1e6
                };
                if ran[0] {
                    gpu_times.peel_ms += ms(0);
                }
                if ran[1] {
                    gpu_times.resolve_ms += ms(1);
                }
                if ran[2] {
                    gpu_times.shade_ms += ms(2);
                }
                if ran[3] {
                    gpu_times.finish_ms += ms(3);
                }
            }
            Ok(q[0])
        };

        let layers_start = Instant::now();
        let mut stack_layers: Vec<Layer> = Vec::new();
        let mut capture_ms = 0.0;
        // Layer 0.
        let mut encoder = device.create_command_encoder(&Default::default());
        encoder.clear_buffer(&accum, 0, None);
        peel_pass(&mut encoder, 0);
        let ran = [true, false, false, false];
        resolve_queries(&mut encoder, &ran);
        self.queue.submit([encoder.finish()]);
        timings.geometry_passes += 1;
        let mut next_count = read_queries(&ran, &mut gpu_times, &[])?;
        let mut rendered = 0u32;
        let mut complete = next_count == 0;
        while next_count > 0 {
            let k = rendered;
            if k == budget {
                complete = false;
                break;
            }
            let mut encoder = device.create_command_encoder(&Default::default());
            resolve_pass(&mut encoder, k);
            peel_pass(&mut encoder, k + 1);
            shade_pass(&mut encoder, k);
            if let Some(c) = &captures {
                c[0].copy_from(&mut encoder, &depth[(k % 2) as usize]);
                c[1].copy_from(&mut encoder, &g_normal);
                c[2].copy_from(&mut encoder, &g_mesh);
                c[3].copy_from(&mut encoder, &layer_out);
            }
            let ran = [true, true, true, false];
            resolve_queries(&mut encoder, &ran);
            self.queue.submit([encoder.finish()]);
            timings.geometry_passes += 2;
            let extra: Vec<&wgpu::Buffer> = captures.iter().flat_map(|c| c.iter().map(|r| &r.buffer)).collect();
            next_count = read_queries(&ran, &mut gpu_times, &extra)?;
            if let Some(c) = &captures {
                let start = Instant::now();
                stack_layers.push(unpack_layer(c)?);
                capture_ms += start.elapsed().as_secs_f64() * 1e3;
            }
            rendered += 1;
            if next_count == 0 {
                complete = true;
            }
        }
        let mut needed = complete.then_some(rendered);
        if !complete && scene.spec.layers.measure_depth_complexity {
            // Keep peeling depth only; layer `rendered` is known to be non-empty.
            let mut k = rendered;
            while k < MEASURE_LIMIT {
                let mut encoder = device.create_command_encoder(&Default::default());
                peel_pass(&mut encoder, k + 1);
                let ran = [true, false, false, false];
                resolve_queries(&mut encoder, &ran);
                self.queue.submit([encoder.finish()]);
                timings.geometry_passes += 1;
                if read_queries(&ran, &mut gpu_times, &[])? == 0 {
                    break;
                }
                k += 1;
            }
            needed = Some(k + 1);
        }
        timings.layers_ms = layers_start.elapsed().as_secs_f64() * 1e3 - capture_ms;
        timings.capture_ms = capture_ms;

        // Background blend and readback.
        let finish_start = Instant::now();
        let composite_read = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("composite read"),
            size: pixels * 4,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        let f32_read = capture.composite_f32.then(|| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("composite f32 read"),
                size: pixels * 16,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        });
        let mut encoder = device.create_command_encoder(&Default::default());
        {
            let tw = ts_writes(6);
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("finish"),
                timestamp_writes: tw.map(|(q, b, e)| wgpu::ComputePassTimestampWrites {
                    query_set: q,
                    beginning_of_pass_write_index: Some(b),
                    end_of_pass_write_index: Some(e),
                }),
            });
            pass.set_pipeline(&self.finish[capture.composite_f32 as usize]);
            pass.set_bind_group(0, &finish_group, &[]);
            pass.dispatch_workgroups(groups.0, groups.1, 1);
        }
        encoder.copy_buffer_to_buffer(&out_rgba8, 0, &composite_read, 0, pixels * 4);
        if let Some(b) = &f32_read {
            encoder.copy_buffer_to_buffer(&out_f32, 0, b, 0, pixels * 16);
        }
        let ran = [false, false, false, true];
        resolve_queries(&mut encoder, &ran);
        self.queue.submit([encoder.finish()]);
        let mut extra = vec![&composite_read];
        extra.extend(f32_read.as_ref());
        read_queries(&ran, &mut gpu_times, &extra)?;
        let composite_rgba8 = read_buffer(&composite_read)?;
        let composite = match &f32_read {
            Some(b) => Some(bytemuck::cast_slice::<u8, [f32; 4]>(&read_buffer(b)?).to_vec()),
            None => None,
        };
        timings.finish_ms = finish_start.elapsed().as_secs_f64() * 1e3;
        timings.gpu = self.timestamps.then_some(gpu_times);

        Ok(GpuImage {
            width: w,
            height: h,
            composite_rgba8,
            composite,
            stack: capture.layers.then_some(LayerStack {
                width: w,
                height: h,
                layers: stack_layers,
            }),
            stats: LayerStats {
                budget,
                rendered,
                complete,
                needed,
            },
            timings,
        })
    }
}

fn unpack_layer(c: &[TextureReadback; 4]) -> Result<Layer> {
    let depth_bytes = c[0].read()?;
    let normal_bytes = c[1].read()?;
    let mesh_bytes = c[2].read()?;
    let colour_bytes = c[3].read()?;
    let mesh: Vec<u32> = bytemuck::pod_collect_to_vec(&mesh_bytes);
    let mut depth: Vec<f32> = bytemuck::pod_collect_to_vec(&depth_bytes);
    let normal4: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&normal_bytes);
    let rgba: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&colour_bytes);
    // Empty pixels hold the depth clear value 1; the stack convention is 0.
    for (d, m) in depth.iter_mut().zip(&mesh) {
        if *m == crate::layers::NO_SAMPLE {
            *d = 0.0;
        }
    }
    Ok(Layer {
        depth,
        mesh,
        normal: normal4.into_iter().map(|n| [n[0], n[1], n[2]]).collect(),
        rgba,
    })
}

// The render worker shares one renderer between threads.
const _: () = {
    const fn is_send_sync<T: Send + Sync>() {}
    is_send_sync::<GpuRenderer>()
};
