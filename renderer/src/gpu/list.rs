//! Per-pixel fragment lists (`list.wgsl`): the pipelines, compiled once per renderer,
//! and one render's lists in a node pool that the renderer keeps between renders.
//!
//! Why a pool kept between renders: wgpu zero-fills a storage buffer before its first
//! use, which for hundreds of MiB costs more than the render; a reused pool is filled
//! once. Its size follows the scenes (it grows to what a scene offered, up to
//! [`FRAGMENT_POOL_BYTES`]), and a render that offers more fragments than the pool holds
//! learns the exact number, so one retry with a pool of that size is exact.

use super::frame::{DEPTH_FORMAT, MESH_FORMAT, NORMAL_FORMAT};
use super::readback::read_buffer;
use crate::error::Result;

/// Bytes of one fragment node (`Node` in list.wgsl).
pub const NODE_BYTES: u64 = 32;

/// The declared memory bound of the fragment pool (further capped by the adapter's
/// largest storage binding).
pub const FRAGMENT_POOL_BYTES: u64 = 512 << 20;

/// Fragments at one pixel that the sort pass can hold (`MAX_PER_PIXEL` in list.wgsl).
pub const MAX_FRAGMENTS_PER_PIXEL: u32 = 64;

/// The WGSL of the fragment-list passes.
pub fn source() -> String {
    format!(
        "enable primitive_index;\n{}\n{}\n{}",
        include_str!("raster.wgsl"),
        include_str!("list_nodes.wgsl"),
        include_str!("list.wgsl")
    )
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ListParams {
    width: u32,
    height: u32,
    capacity: u32,
    eps: f32,
    surface_layer: u32,
    depth_layer: u32,
    _pad: [u32; 2],
}

/// What the collect and sort passes found (`Summary` in list.wgsl).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ListSummary {
    /// Fragments offered to the pool (stored or not).
    pub offered: u32,
    /// Most fragments at one pixel.
    pub longest: u32,
    /// Most layers at one pixel.
    pub layers: u32,
    /// Pixels with more fragments than [`MAX_FRAGMENTS_PER_PIXEL`].
    pub overflowed: u32,
}

pub(crate) struct ListPipelines {
    pub layout: wgpu::BindGroupLayout,
    pub collect: wgpu::RenderPipeline,
    pub sort: wgpu::ComputePipeline,
    pub depth: wgpu::RenderPipeline,
    pub surface: wgpu::RenderPipeline,
}

impl ListPipelines {
    /// Compiles the passes; the device must have `Features::PRIMITIVE_INDEX`.
    pub fn new(
        device: &wgpu::Device,
        frame_layout: &wgpu::BindGroupLayout,
        vertex_layout: &wgpu::VertexBufferLayout<'_>,
        primitive: wgpu::PrimitiveState,
    ) -> ListPipelines {
        let visibility = wgpu::ShaderStages::FRAGMENT | wgpu::ShaderStages::COMPUTE;
        let storage = |binding| {
            super::buffer_entry(
                binding,
                visibility,
                wgpu::BufferBindingType::Storage { read_only: false },
            )
        };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("fragment lists"),
            entries: &[
                super::buffer_entry(0, visibility, wgpu::BufferBindingType::Uniform),
                storage(1),
                storage(2),
                storage(3),
                storage(4),
            ],
        });
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("list.wgsl"),
            source: wgpu::ShaderSource::Wgsl(source().into()),
        });
        let with_frame = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("collect"),
            bind_group_layouts: &[Some(frame_layout), Some(&layout)],
            immediate_size: 0,
        });
        let lists_only = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("fragment lists"),
            bind_group_layouts: &[None, Some(&layout)],
            immediate_size: 0,
        });
        // The collect pass tests nothing: a depth attachment only because a render pass
        // needs one, and every fragment reaches the shader.
        let no_test = wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::Always),
            stencil: Default::default(),
            bias: Default::default(),
        };
        let collect = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("collect fragments"),
            layout: Some(&with_frame),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[Some(vertex_layout.clone())],
            },
            primitive,
            depth_stencil: Some(no_test),
            multisample: Default::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_collect"),
                compilation_options: Default::default(),
                targets: &[],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sort = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("sort fragments"),
            layout: Some(&lists_only),
            module: &module,
            entry_point: Some("sort_pixels"),
            compilation_options: Default::default(),
            cache: None,
        });
        let fullscreen = |label, entry, targets: &[Option<wgpu::ColorTargetState>], depth| {
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&lists_only),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_fullscreen"),
                    compilation_options: Default::default(),
                    buffers: &[],
                },
                primitive: Default::default(),
                depth_stencil: depth,
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let depth = fullscreen(
            "layer depth from lists",
            "fs_layer_depth",
            &[],
            Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Always),
                stencil: Default::default(),
                bias: Default::default(),
            }),
        );
        let target = |format| {
            Some(wgpu::ColorTargetState {
                format,
                blend: None,
                write_mask: wgpu::ColorWrites::ALL,
            })
        };
        let surface = fullscreen(
            "layer surface from lists",
            "fs_layer_surface",
            &[target(NORMAL_FORMAT), target(MESH_FORMAT)],
            None,
        );
        ListPipelines {
            layout,
            collect,
            sort,
            depth,
            surface,
        }
    }
}

/// A node pool and its capacity in nodes.
pub(crate) struct Pool {
    pub buffer: wgpu::Buffer,
    pub nodes: u64,
}

impl Pool {
    pub fn new(device: &wgpu::Device, nodes: u64) -> Pool {
        Pool {
            buffer: device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("fragment pool"),
                size: nodes.max(1) * NODE_BYTES,
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            }),
            nodes: nodes.max(1),
        }
    }
}

/// One render's fragment lists.
pub(crate) struct FragmentLists {
    params: wgpu::Buffer,
    heads: wgpu::Buffer,
    summary: wgpu::Buffer,
    summary_read: wgpu::Buffer,
    pub group: wgpu::BindGroup,
    width: u32,
    height: u32,
    capacity: u32,
    eps: f32,
}

impl FragmentLists {
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        layout: &wgpu::BindGroupLayout,
        pool: &Pool,
        width: u32,
        height: u32,
        per_layer: bool,
    ) -> FragmentLists {
        let pixels = width as u64 * height as u64;
        let buffer = |label, size: u64, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as B;
        let params = buffer(
            "list params",
            std::mem::size_of::<ListParams>() as u64,
            B::UNIFORM | B::COPY_DST,
        );
        let heads = buffer("list heads", pixels * 4, B::STORAGE | B::COPY_DST);
        let summary = buffer("list summary", 16, B::STORAGE | B::COPY_DST | B::COPY_SRC);
        let summary_read = buffer("list summary read", 16, B::COPY_DST | B::MAP_READ);
        // Only the per-layer passes read a pixel's layer count back.
        let counts = if per_layer { pixels * 4 } else { 4 };
        let layer_counts = buffer("layers per pixel", counts, B::STORAGE);
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("fragment lists"),
            layout,
            entries: &[
                wgpu::BindGroupEntry {
                    binding: 0,
                    resource: params.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 1,
                    resource: heads.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 2,
                    resource: pool.buffer.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 3,
                    resource: summary.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 4,
                    resource: layer_counts.as_entire_binding(),
                },
            ],
        });
        let lists = FragmentLists {
            params,
            heads,
            summary,
            summary_read,
            group,
            width,
            height,
            capacity: pool.nodes.min(u32::MAX as u64 - 1) as u32,
            eps: crate::layers::DEPTH_MERGE_EPSILON,
        };
        // The collect and sort passes read the size and capacity from the same uniform.
        lists.set_layers(queue, 0, 0);
        lists
    }

    /// Sets the layers the next submission's full-screen passes extract.
    pub fn set_layers(&self, queue: &wgpu::Queue, surface_layer: u32, depth_layer: u32) {
        let p = ListParams {
            width: self.width,
            height: self.height,
            capacity: self.capacity,
            eps: self.eps,
            surface_layer,
            depth_layer,
            _pad: [0; 2],
        };
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
    }

    /// Empties the lists (before the collect pass).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(&self.heads, 0, None);
        encoder.clear_buffer(&self.summary, 0, None);
    }

    /// Sorts and merges every pixel's list, then copies the summary for [`Self::read_summary`].
    pub fn sort(&self, pipelines: &ListPipelines, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&pipelines.sort);
        pass.set_bind_group(1, &self.group, &[]);
        pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
    }

    pub fn copy_summary(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_buffer_to_buffer(&self.summary, 0, &self.summary_read, 0, 16);
    }

    pub fn summary_buffer(&self) -> &wgpu::Buffer {
        &self.summary_read
    }

    /// Reads the summary once its buffer is mapped (by the submission that copied it).
    pub fn read_summary(&self) -> Result<ListSummary> {
        let bytes = read_buffer(&self.summary_read)?;
        let v: &[u32] = bytemuck::cast_slice(&bytes);
        Ok(ListSummary {
            offered: v[0],
            longest: v[1],
            layers: v[2],
            overflowed: v[3],
        })
    }
}
