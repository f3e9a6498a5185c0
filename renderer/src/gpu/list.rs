//! Per-pixel fragment lists (`list.wgsl`): the pipelines, compiled once per renderer,
//! and one render's lists in a node pool that the renderer keeps between renders.
//!
//! Why a pool kept between renders: wgpu zero-fills a storage buffer before its first
//! use, which for hundreds of MiB costs more than the render; a reused pool is filled
//! once. Its size follows the scenes (it grows to what a scene offered, up to
//! [`FRAGMENT_POOL_BYTES`]), and a render that offers more fragments than the pool holds
//! learns the exact number, so one retry with a pool of that size is exact.

use super::frame::{DEPTH_FORMAT, MESH_FORMAT, NORMAL_FORMAT};
use super::readback::{empty_buffer, read_buffer};
use super::shader::SceneConstants;
use crate::error::{RenderError, Result};

/// Bytes of one fragment node (`Node` in list_nodes.wgsl).
pub const NODE_BYTES: u64 = 32;

/// Bytes of one fragment slot (a node without its link), stored as a depth and a
/// vector of the normal's bits (or a label's glyph coverage) and a packed id, in two
/// arrays (`pack_slot` in list_nodes.wgsl).
pub const SLOT_BYTES: u64 = 20;

/// Slots pack a fragment's mesh above its primitive: meshes (model and labels) must be
/// fewer than this, and triangles per mesh fewer than [`SLOT_PRIMITIVES`].
pub const SLOT_MESHES: usize = 256;
pub const SLOT_PRIMITIVES: usize = 1 << 24;

/// Bytes of a slot in its largest array (the packed fragments'), which must fit the
/// adapter's largest storage binding.
pub const SLOT_ARRAY_BYTES: u64 = 16;

/// Fragment slots per pixel a one-pass render starts with: the fragments are stored
/// there, found by the pixel's own counter, instead of linked into the pool. Four hold
/// every fragment of almost every pixel of a closed mesh seen from outside (the bunny at
/// 1024²: 99.98 % of its pixels); a scene that has more renders again with eight.
pub const SLOTS_PER_PIXEL: u32 = 4;

/// The most slots per pixel: the one-pass composite's registers (onepass.wgsl). Deeper
/// scenes take the lists.
pub const MAX_SLOTS_PER_PIXEL: u32 = 8;

/// The slots per pixel that hold `fragments`: 4 or 8, so that the composite reads a
/// pixel's depths as one or two vectors; 0 beyond [`MAX_SLOTS_PER_PIXEL`].
pub fn slots_for(fragments: u32) -> u32 {
    match fragments {
        0..=4 => 4,
        5..=MAX_SLOTS_PER_PIXEL => MAX_SLOTS_PER_PIXEL,
        _ => 0,
    }
}

const SUMMARY_BYTES: u64 = 20;

/// Storage buffers the one-pass composite binds in its stage (3 of its own and the
/// lists' 8); an adapter with fewer per stage renders by depth peeling only.
pub const STORAGE_BUFFERS_PER_STAGE: u32 = 11;

/// The side of a tile (`TILE` in list_nodes.wgsl).
const TILE: u32 = 8;

/// The words of the tiles' buffer after its three tile arrays: the two counts, the
/// background as a packed pixel, and its four f32 bits (`BACKGROUND_AT` in
/// list_nodes.wgsl).
const TILE_TAIL_WORDS: u64 = 2 + 5;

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
    slots: u32,
    first_label: u32,
}

/// What the collect and sort passes found (`Summary` in list.wgsl).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct ListSummary {
    /// Fragments offered to the pool (stored or not); 0 with slots, where nothing goes
    /// to the pool (a pixel beyond its slots is counted in `beyond_slots`).
    pub offered: u32,
    /// Most fragments at one pixel.
    pub longest: u32,
    /// Most layers at one pixel.
    pub layers: u32,
    /// Pixels with more fragments than [`MAX_FRAGMENTS_PER_PIXEL`].
    pub overflowed: u32,
    /// Pixels with more fragments than slots (slots only).
    pub beyond_slots: u32,
    /// Slots per pixel the render had (0: the fragments went to the pool).
    pub slots: u32,
}

impl ListSummary {
    /// Bytes of fragment memory one render of `pixels` pixels used: with slots, every
    /// pixel's counter and slots; with lists, every pixel's head and the nodes filled.
    pub fn memory_bytes(&self, pixels: u64) -> u64 {
        if self.slots > 0 {
            (4 + self.slots as u64 * SLOT_BYTES) * pixels
        } else {
            4 * pixels + self.offered as u64 * NODE_BYTES
        }
    }
}

pub(crate) struct ListPipelines {
    pub layout: wgpu::BindGroupLayout,
    /// The collect into the pool, for scenes without labels ([0]) and with them ([1]):
    /// without, no fragment reads the glyph atlas (`LABELS` in raster.wgsl).
    pub collect: [wgpu::RenderPipeline; 2],
    /// The one-pass path's collect into slots, likewise.
    pub collect_slots: [wgpu::RenderPipeline; 2],
    pub sort: wgpu::ComputePipeline,
    /// The tile lists and their dispatches (slots only), and the layout of the
    /// dispatches' arguments (group 2).
    pub compact_tiles: wgpu::ComputePipeline,
    pub dispatch_tiles: wgpu::ComputePipeline,
    pub tile_args_layout: wgpu::BindGroupLayout,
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
                storage(5),
                storage(6),
                storage(7),
                storage(8),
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
        let collect_with = |label, entry, labels: bool| {
            let constants = SceneConstants::raster(labels);
            let options = wgpu::PipelineCompilationOptions {
                constants: &constants,
                ..Default::default()
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(label),
                layout: Some(&with_frame),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
                    compilation_options: options.clone(),
                    buffers: &[Some(vertex_layout.clone())],
                },
                primitive,
                depth_stencil: Some(no_test.clone()),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: options,
                    targets: &[],
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        let collect = [false, true].map(|labels| collect_with("collect fragments", "fs_collect", labels));
        let collect_slots =
            [false, true].map(|labels| collect_with("collect fragments into slots", "fs_collect_slots", labels));
        let sort = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("sort fragments"),
            layout: Some(&lists_only),
            module: &module,
            entry_point: Some("sort_pixels"),
            compilation_options: Default::default(),
            cache: None,
        });
        let tile_args_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tile dispatches"),
            entries: &[super::buffer_entry(
                0,
                wgpu::ShaderStages::COMPUTE,
                wgpu::BufferBindingType::Storage { read_only: false },
            )],
        });
        let with_tile_args = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("tile lists"),
            bind_group_layouts: &[None, Some(&layout), Some(&tile_args_layout)],
            immediate_size: 0,
        });
        let tile_pipeline = |entry| {
            device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(entry),
                layout: Some(&with_tile_args),
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            })
        };
        let compact_tiles = tile_pipeline("compact_tiles");
        let dispatch_tiles = tile_pipeline("dispatch_tiles");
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
            collect_slots,
            sort,
            compact_tiles,
            dispatch_tiles,
            tile_args_layout,
            depth,
            surface,
        }
    }
}

/// A node pool and its capacity in nodes; kept between renders, because wgpu zero-fills
/// a storage buffer before its first use.
pub(crate) struct Pool {
    pub buffer: wgpu::Buffer,
    pub nodes: u64,
}

impl Pool {
    pub fn new(device: &wgpu::Device, label: &str, nodes: u64, node_bytes: u64) -> Pool {
        Pool {
            buffer: empty_buffer(device, label, nodes.max(1) * node_bytes, wgpu::BufferUsages::STORAGE),
            nodes: nodes.max(1),
        }
    }
}

/// One render's fragment lists.
pub(crate) struct FragmentLists {
    params: wgpu::Buffer,
    heads: wgpu::Buffer,
    counts: wgpu::Buffer,
    summary: wgpu::Buffer,
    summary_read: wgpu::Buffer,
    pub group: wgpu::BindGroup,
    /// The tiles' flags and lists (list_nodes.wgsl), and their dispatches' arguments
    /// with the group that binds them: slots only.
    tiles: wgpu::Buffer,
    tile_args: Option<(wgpu::Buffer, wgpu::BindGroup)>,
    /// Where the tiles without fragments and the background are read back (slots only).
    empty_tiles_read: Option<wgpu::Buffer>,
    width: u32,
    height: u32,
    capacity: u32,
    eps: f32,
    slots: u32,
    /// Meshes from this id on are labels (`is_label_mesh` in list_nodes.wgsl).
    first_label: u32,
}

/// The pixels' fragment slots: their depths and packed fragments (list_nodes.wgsl),
/// kept between renders like the pool.
pub(crate) struct Slots {
    depths: wgpu::Buffer,
    fragments: wgpu::Buffer,
    pub capacity: u64,
}

impl Slots {
    pub fn new(device: &wgpu::Device, capacity: u64) -> Slots {
        let capacity = capacity.max(1);
        let buffer = |label, bytes: u64| empty_buffer(device, label, capacity * bytes, wgpu::BufferUsages::STORAGE);
        Slots {
            depths: buffer("slot depths", 4),
            fragments: buffer("slot fragments", SLOT_ARRAY_BYTES),
            capacity,
        }
    }
}

/// Where a render's fragments go: the pool, or (one-pass path) the pixels' slots.
pub(crate) struct ListMemory<'a> {
    pub pool: &'a Pool,
    /// The slots and how many each pixel has (they hold at least width × height × that);
    /// with them, nothing goes to the pool.
    pub slots: Option<(&'a Slots, u32)>,
}

impl FragmentLists {
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        pipelines: &ListPipelines,
        memory: &ListMemory<'_>,
        width: u32,
        height: u32,
        first_label: u32,
        per_layer: bool,
    ) -> FragmentLists {
        let pool = memory.pool;
        let pixels = width as u64 * height as u64;
        let buffer = |label, size: u64, usage| empty_buffer(device, label, size, usage);
        use wgpu::BufferUsages as B;
        let params = buffer(
            "list params",
            std::mem::size_of::<ListParams>() as u64,
            B::UNIFORM | B::COPY_DST,
        );
        let slots_per_pixel = memory.slots.map_or(0, |(_, n)| n);
        // With slots nothing is linked into the pool, so the heads are a placeholder.
        let heads_size = if slots_per_pixel > 0 { 4 } else { pixels * 4 };
        let heads = buffer("list heads", heads_size, B::STORAGE | B::COPY_DST);
        let summary = buffer("list summary", SUMMARY_BYTES, B::STORAGE | B::COPY_DST | B::COPY_SRC);
        let summary_read = buffer("list summary read", SUMMARY_BYTES, B::COPY_DST | B::MAP_READ);
        // Only the per-layer passes read a pixel's layer count back.
        let counts = if per_layer { pixels * 4 } else { 4 };
        let layer_counts = buffer("layers per pixel", counts, B::STORAGE);
        // The pixels' fragment counters: only where there are slots to count into.
        let counts = buffer(
            "fragments per pixel",
            if slots_per_pixel > 0 { pixels * 4 } else { 4 },
            B::STORAGE | B::COPY_DST,
        );
        let tile_count = (width.div_ceil(TILE) * height.div_ceil(TILE)) as u64;
        let tiles = buffer(
            "tiles",
            if slots_per_pixel > 0 {
                (3 * tile_count + TILE_TAIL_WORDS) * 4
            } else {
                4
            },
            B::STORAGE | B::COPY_DST | B::COPY_SRC,
        );
        let empty_tiles_read = (slots_per_pixel > 0).then(|| {
            buffer(
                "tiles without fragments read",
                (tile_count + TILE_TAIL_WORDS) * 4,
                B::COPY_DST | B::MAP_READ,
            )
        });
        let tile_args = (slots_per_pixel > 0).then(|| {
            let args = buffer("tile dispatches", 24, B::STORAGE | B::INDIRECT | B::COPY_DST);
            let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("tile dispatches"),
                layout: &pipelines.tile_args_layout,
                entries: &[wgpu::BindGroupEntry {
                    binding: 0,
                    resource: args.as_entire_binding(),
                }],
            });
            (args, group)
        });
        // Without slots the shaders' slot arrays still need bindings: placeholders.
        let no_slots;
        let slots = match memory.slots {
            Some((slots, _)) => slots,
            None => {
                no_slots = Slots::new(device, 1);
                &no_slots
            }
        };
        let group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("fragment lists"),
            layout: &pipelines.layout,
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
                wgpu::BindGroupEntry {
                    binding: 5,
                    resource: counts.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 6,
                    resource: slots.depths.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 7,
                    resource: slots.fragments.as_entire_binding(),
                },
                wgpu::BindGroupEntry {
                    binding: 8,
                    resource: tiles.as_entire_binding(),
                },
            ],
        });
        let lists = FragmentLists {
            params,
            heads,
            counts,
            tiles,
            tile_args,
            empty_tiles_read,
            summary,
            summary_read,
            group,
            width,
            height,
            capacity: pool.nodes.min(u32::MAX as u64 - 1) as u32,
            eps: crate::layers::DEPTH_MERGE_EPSILON,
            slots: slots_per_pixel,
            first_label,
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
            slots: self.slots,
            first_label: self.first_label,
        };
        queue.write_buffer(&self.params, 0, bytemuck::bytes_of(&p));
    }

    /// Empties the lists (before the collect pass).
    pub fn clear(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.clear_buffer(&self.heads, 0, None);
        if self.slots > 0 {
            encoder.clear_buffer(&self.counts, 0, None);
            encoder.clear_buffer(&self.tiles, 0, None);
        }
        if let Some((args, _)) = &self.tile_args {
            encoder.clear_buffer(args, 0, None);
        }
        encoder.clear_buffer(&self.summary, 0, None);
    }

    /// Sorts and merges every pixel's list, then copies the summary for [`Self::read_summary`].
    pub fn sort(&self, pipelines: &ListPipelines, pass: &mut wgpu::ComputePass<'_>) {
        pass.set_pipeline(&pipelines.sort);
        pass.set_bind_group(1, &self.group, &[]);
        pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
    }

    pub fn copy_summary(&self, encoder: &mut wgpu::CommandEncoder) {
        encoder.copy_buffer_to_buffer(&self.summary, 0, &self.summary_read, 0, SUMMARY_BYTES);
        if let Some(read) = &self.empty_tiles_read {
            // The list of the tiles without fragments, the counts and the background.
            let tiles = self.tile_count();
            encoder.copy_buffer_to_buffer(&self.tiles, 2 * tiles * 4, read, 0, (tiles + TILE_TAIL_WORDS) * 4);
        }
    }

    fn tile_count(&self) -> u64 {
        (self.width.div_ceil(TILE) * self.height.div_ceil(TILE)) as u64
    }

    /// The buffer to map with the submission that copied the tiles without fragments
    /// (slots only).
    pub fn empty_tiles_buffer(&self) -> Option<&wgpu::Buffer> {
        self.empty_tiles_read.as_ref()
    }

    /// Writes the background into every pixel of the tiles without fragments, which
    /// the composite never touched: RGBA8 rows of `width` pixels, and the f32
    /// composite where it was kept. The values are the GPU's own (`background_value`
    /// in onepass.wgsl), so these pixels have the bits the composite gives a pixel
    /// without fragments. Slots only, once the buffer is mapped.
    pub fn fill_empty_tiles(&self, rgba8: &mut [u8], mut f32s: Option<&mut [[f32; 4]]>) -> Result<()> {
        let Some(read) = &self.empty_tiles_read else {
            return Ok(());
        };
        let words: Vec<u32> = bytemuck::pod_collect_to_vec(&read_buffer(read)?);
        let tiles = self.tile_count() as usize;
        let empty = words[tiles + 1] as usize;
        if empty > tiles {
            return Err(RenderError::Gpu(format!(
                "the GPU listed {empty} tiles without fragments of {tiles}"
            )));
        }
        let at = tiles + 2;
        // The bytes as the GPU stored them (the words were read in native order).
        let packed = words[at].to_ne_bytes();
        let background = [0, 1, 2, 3].map(|c| f32::from_bits(words[at + 1 + c]));
        let (w, h) = (self.width as usize, self.height as usize);
        let across = w.div_ceil(TILE as usize);
        for &tile in &words[..empty] {
            let tile = tile as usize;
            if tile >= tiles {
                return Err(RenderError::Gpu(format!("the GPU listed tile {tile} of {tiles}")));
            }
            let (x0, y0) = ((tile % across) * TILE as usize, (tile / across) * TILE as usize);
            let x1 = (x0 + TILE as usize).min(w);
            for y in y0..(y0 + TILE as usize).min(h) {
                for px in rgba8[(y * w + x0) * 4..(y * w + x1) * 4].chunks_exact_mut(4) {
                    px.copy_from_slice(&packed);
                }
                if let Some(f) = f32s.as_deref_mut() {
                    f[y * w + x0..y * w + x1].fill(background);
                }
            }
        }
        Ok(())
    }

    /// Lists the tiles with fragments and those without, and sets the composite's
    /// dispatch over the first (after the collect pass; slots only).
    pub fn list_tiles(&self, pipelines: &ListPipelines, pass: &mut wgpu::ComputePass<'_>) {
        let Some((_, args_group)) = &self.tile_args else { return };
        let tiles = self.tile_count() as u32;
        pass.set_bind_group(1, &self.group, &[]);
        pass.set_bind_group(2, args_group, &[]);
        pass.set_pipeline(&pipelines.compact_tiles);
        pass.dispatch_workgroups(tiles.div_ceil(64), 1, 1);
        pass.set_pipeline(&pipelines.dispatch_tiles);
        pass.dispatch_workgroups(1, 1, 1);
    }

    /// The indirect arguments of the composite's dispatch over the tiles with
    /// fragments (offset 0); slots only.
    pub fn tile_dispatches(&self) -> Option<&wgpu::Buffer> {
        self.tile_args.as_ref().map(|(args, _)| args)
    }

    /// Whether this render's fragments go to slots first (the one-pass path's collect).
    pub fn has_slots(&self) -> bool {
        self.slots > 0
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
            beyond_slots: v[4],
            slots: self.slots,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slots_come_in_fours_and_eights_and_none_beyond_eight() {
        // An empty pixel, or one of 1–4 fragments: one vector of depths.
        for n in 0..=4 {
            assert_eq!(slots_for(n), 4, "{n}");
        }
        for n in 5..=8 {
            assert_eq!(slots_for(n), 8, "{n}");
        }
        // Deeper than the registers: the lists.
        for n in [9, MAX_FRAGMENTS_PER_PIXEL, MAX_FRAGMENTS_PER_PIXEL + 1, u32::MAX] {
            assert_eq!(slots_for(n), 0, "{n}");
        }
    }

    #[test]
    fn slot_memory_is_every_pixel_s_and_list_memory_what_was_filled() {
        let pixels = 1000;
        let slots = ListSummary {
            slots: 8,
            ..Default::default()
        };
        assert_eq!(slots.memory_bytes(pixels), (4 + 8 * SLOT_BYTES) * pixels);
        let lists = ListSummary {
            offered: 250,
            ..Default::default()
        };
        assert_eq!(lists.memory_bytes(pixels), 4 * pixels + 250 * NODE_BYTES);
        assert_eq!(ListSummary::default().memory_bytes(0), 0);
    }
}
