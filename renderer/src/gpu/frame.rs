//! One render's GPU resources (targets, bind groups, queries, readback buffers) and
//! the passes that use them. [`super::GpuRenderer::render`] sequences the passes.

use super::list::{FragmentLists, ListMemory};
use super::readback::{TextureReadback, filled_buffer, map_all, read_buffer};
use super::shader::SceneConstants;
use super::uniforms::{FinishUniform, FrameUniform, ShadeUniform, Vertex, materials};
use super::{Capture, GpuGeometry, GpuRenderer, GpuStageTimes, RenderPath, ShadePass};
use crate::error::Result;
use crate::labels::PlacedLabel;
use crate::layers::{Layer, NO_SAMPLE};
use crate::scene::Scene;

pub(crate) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
pub(crate) const NORMAL_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
pub(crate) const MESH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Uint;
pub(crate) const LAYER_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
pub(crate) const NEXT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R32Float;

/// The passes whose GPU time is measured (timestamp pair `2·stage`, `2·stage + 1`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stage {
    Peel = 0,
    Resolve = 1,
    Shade = 2,
    Finish = 3,
    Collect = 4,
    Sort = 5,
    OnePass = 6,
}

const STAGES: u32 = 7;
/// Each query-resolve destination must be 256-byte aligned: the occlusion count at 0,
/// then one slot per stage holding its begin and end timestamps.
const SLOT: u64 = wgpu::QUERY_RESOLVE_BUFFER_ALIGNMENT;
const QUERY_BYTES: u64 = SLOT * (1 + STAGES as u64);

pub(crate) struct Frame<'a> {
    r: &'a GpuRenderer,
    scene: &'a Scene,
    geometry: &'a GpuGeometry,
    /// What the scene's structure compiles into its pipelines.
    constants: SceneConstants,
    /// The labels' quads (per render: they depend on the camera), or None.
    labels: Option<(wgpu::Buffer, wgpu::Buffer)>,
    width: u32,
    height: u32,
    pub pixels: u64,
    depth: [wgpu::Texture; 2],
    depth_views: [wgpu::TextureView; 2],
    priority_view: wgpu::TextureView,
    g_normal: wgpu::Texture,
    g_mesh: wgpu::Texture,
    normal_view: wgpu::TextureView,
    mesh_view: wgpu::TextureView,
    layer_out: wgpu::Texture,
    next_out: wgpu::Texture,
    pub accum: wgpu::Buffer,
    out_rgba8: wgpu::Buffer,
    out_f32: wgpu::Buffer,
    frame_groups: [wgpu::BindGroup; 2],
    layer_groups: [wgpu::BindGroup; 2],
    shade_groups: [wgpu::BindGroup; 2],
    finish_group: wgpu::BindGroup,
    /// The per-layer shade pass (per-layer path only).
    shade_pipeline: Option<wgpu::ComputePipeline>,
    /// The one-pass composite and its group 0 (one-pass path only).
    /// The one-pass composite, its group, and (slots) its entry for empty tiles.
    one_pass: Option<(wgpu::ComputePipeline, wgpu::BindGroup, Option<wgpu::ComputePipeline>)>,
    occlusion: wgpu::QuerySet,
    timestamps: Option<wgpu::QuerySet>,
    query_resolve: wgpu::Buffer,
    query_read: wgpu::Buffer,
    /// Depth, normal, mesh, colour and next-distance readbacks of one layer (capture only).
    captures: Option<[TextureReadback; 5]>,
    capture: Capture,
    /// Present when the layers come from fragment lists instead of depth peeling.
    pub lists: Option<FragmentLists>,
}

impl<'a> Frame<'a> {
    /// With list `memory`, the frame forms its layers from fragment lists in it; on the
    /// one-pass path (which needs it) it holds no per-layer image at all.
    pub fn new(
        r: &'a GpuRenderer,
        scene: &'a Scene,
        geometry: &'a GpuGeometry,
        capture: Capture,
        memory: Option<&ListMemory<'_>>,
        path: RenderPath,
    ) -> Result<Frame<'a>> {
        let per_layer = path == RenderPath::PerLayer;
        use wgpu::TextureUsages as U;
        let device = &r.device;
        let (width, height) = (scene.width(), scene.height());
        let pixels = width as u64 * height as u64;
        let filled = |label, bytes: &[u8], usage| filled_buffer(device, &r.queue, label, bytes, usage);
        let uniform = |label, bytes: &[u8]| filled(label, bytes, wgpu::BufferUsages::UNIFORM);
        let frame_buf = uniform("frame", bytemuck::bytes_of(&FrameUniform::new(scene)));
        let shade_buf = uniform("shade", bytemuck::bytes_of(&ShadeUniform::new(scene)));
        let finish_buf = uniform("finish", bytemuck::bytes_of(&FinishUniform::new(scene)));
        let materials = materials(scene);
        let material_buf = filled(
            "materials",
            bytemuck::cast_slice(&materials),
            wgpu::BufferUsages::STORAGE,
        );

        let texture = |label, format, usage, (w, h): (u32, u32)| {
            device.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let full = (width, height);
        // The one-pass path binds the per-layer images only to satisfy the layouts.
        let layer_size = if per_layer { full } else { (1, 1) };
        // The glyph atlas (1×1 and empty without labels, to satisfy the layout).
        let atlas = &scene.atlas;
        let (aw, ah) = (atlas.width.max(1), atlas.height.max(1));
        let max_side = r.device.limits().max_texture_dimension_2d;
        if aw.max(ah) > max_side {
            return Err(crate::error::RenderError::Limit(format!(
                "the label atlas is {aw}×{ah}; this adapter allows {max_side}"
            )));
        }
        let atlas_texture = texture(
            "label atlas",
            wgpu::TextureFormat::R8Unorm,
            U::TEXTURE_BINDING | U::COPY_DST,
            (aw, ah),
        );
        let atlas_bytes = if atlas.coverage.is_empty() {
            vec![0u8]
        } else {
            atlas.coverage.clone()
        };
        r.queue.write_texture(
            wgpu::TexelCopyTextureInfo {
                texture: &atlas_texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            &atlas_bytes,
            wgpu::TexelCopyBufferLayout {
                offset: 0,
                bytes_per_row: Some(aw),
                rows_per_image: Some(ah),
            },
            wgpu::Extent3d {
                width: aw,
                height: ah,
                depth_or_array_layers: 1,
            },
        );
        let atlas_view = atlas_texture.create_view(&Default::default());
        let labels = (!scene.labels.is_empty()).then(|| {
            let mut vertices = Vec::with_capacity(4 * scene.labels.len());
            let mut indices: Vec<u32> = Vec::with_capacity(6 * scene.labels.len());
            for l in &scene.labels {
                let base = vertices.len() as u32;
                for k in 0..4 {
                    // Relative to the model's origin, as the meshes' vertices are.
                    let c = l.corners[k];
                    let origin = scene.model.origin;
                    vertices.push(Vertex {
                        position: [0, 1, 2].map(|i| (c[i] - origin[i]) as f32),
                        normal: l.normal.map(|v| v as f32),
                        uv: l.uv[k].map(|v| v as f32),
                    });
                }
                indices.extend(PlacedLabel::TRIANGLES.iter().flatten().map(|&i| base + i as u32));
            }
            (
                filled(
                    "label vertices",
                    bytemuck::cast_slice(&vertices),
                    wgpu::BufferUsages::VERTEX,
                ),
                filled(
                    "label indices",
                    bytemuck::cast_slice(&indices),
                    wgpu::BufferUsages::INDEX,
                ),
            )
        });
        let depth = [
            texture(
                "depth a",
                DEPTH_FORMAT,
                U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
                layer_size,
            ),
            texture(
                "depth b",
                DEPTH_FORMAT,
                U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
                layer_size,
            ),
        ];
        let priority = texture("priority", DEPTH_FORMAT, U::RENDER_ATTACHMENT, full);
        let g_normal = texture(
            "normal",
            NORMAL_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
            layer_size,
        );
        let g_mesh = texture(
            "mesh",
            MESH_FORMAT,
            U::RENDER_ATTACHMENT | U::TEXTURE_BINDING | U::COPY_SRC,
            layer_size,
        );
        // Without capture the shader never stores to them; 1×1 satisfies the layout.
        let (layer_out, next_out) = if capture.layers {
            (
                texture("layer colour", LAYER_FORMAT, U::STORAGE_BINDING | U::COPY_SRC, full),
                texture("next distance", NEXT_FORMAT, U::STORAGE_BINDING | U::COPY_SRC, full),
            )
        } else {
            (
                texture("layer colour (unused)", LAYER_FORMAT, U::STORAGE_BINDING, (1, 1)),
                texture("next distance (unused)", NEXT_FORMAT, U::STORAGE_BINDING, (1, 1)),
            )
        };
        let storage = |label, size: u64, extra: wgpu::BufferUsages| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::STORAGE | extra,
                mapped_at_creation: false,
            })
        };
        let accum_size = if per_layer { pixels * 16 } else { 16 };
        let accum = storage("accum", accum_size, wgpu::BufferUsages::COPY_DST);
        let out_rgba8 = storage("composite rgba8", pixels * 4, wgpu::BufferUsages::COPY_SRC);
        let f32_size = if capture.composite_f32 { pixels * 16 } else { 16 };
        let out_f32 = storage("composite f32", f32_size, wgpu::BufferUsages::COPY_SRC);

        let view = |t: &wgpu::Texture| t.create_view(&Default::default());
        let depth_views = [view(&depth[0]), view(&depth[1])];
        let normal_view = view(&g_normal);
        let mesh_view = view(&g_mesh);
        let layer_out_view = view(&layer_out);
        let next_out_view = view(&next_out);
        let tex = wgpu::BindingResource::TextureView;
        let entry = |binding, resource| wgpu::BindGroupEntry { binding, resource };
        let group = |label, layout: &wgpu::BindGroupLayout, entries: &[wgpu::BindGroupEntry]| {
            device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some(label),
                layout,
                entries,
            })
        };
        // Index p = k % 2: layer k is peeled into depth[p]; its predecessor is depth[1 − p].
        let frame_groups = [0, 1].map(|p| {
            group(
                "frame",
                &r.frame_layout,
                &[
                    entry(0, frame_buf.as_entire_binding()),
                    entry(1, tex(&depth_views[1 - p])),
                    entry(2, tex(&atlas_view)),
                ],
            )
        });
        let layer_groups = [0, 1].map(|p| group("layer depth", &r.layer_layout, &[entry(0, tex(&depth_views[p]))]));
        let shade_groups = [0, 1].map(|p| {
            group(
                "shade",
                &r.shade_layout,
                &[
                    entry(0, shade_buf.as_entire_binding()),
                    entry(1, material_buf.as_entire_binding()),
                    entry(2, tex(&depth_views[p])),
                    entry(3, tex(&normal_view)),
                    entry(4, tex(&mesh_view)),
                    entry(5, accum.as_entire_binding()),
                    entry(6, tex(&layer_out_view)),
                    entry(7, tex(&depth_views[1 - p])),
                    entry(8, tex(&next_out_view)),
                ],
            )
        });
        let finish_group = group(
            "finish",
            &r.finish_layout,
            &[
                entry(0, finish_buf.as_entire_binding()),
                entry(1, accum.as_entire_binding()),
                entry(2, out_rgba8.as_entire_binding()),
                entry(3, out_f32.as_entire_binding()),
            ],
        );
        let constants = SceneConstants::of(scene);
        let shade_pipeline = match path {
            RenderPath::PerLayer => Some(r.shade_pipeline(
                &scene.effects,
                ShadePass::Layer {
                    capture: capture.layers,
                },
                constants,
            )?),
            RenderPath::OnePass => None,
        };
        let one_pass = match (path, &r.one_pass_layout) {
            (RenderPath::OnePass, Some((layout, _))) => {
                let slots = memory.is_some_and(|m| m.slots.is_some());
                let pass = |background| ShadePass::OnePass {
                    keep_f32: capture.composite_f32,
                    slots,
                    background,
                };
                let pipeline = r.shade_pipeline(&scene.effects, pass(false), constants)?;
                let background = if slots {
                    Some(r.shade_pipeline(&scene.effects, pass(true), constants)?)
                } else {
                    None
                };
                let group = group(
                    "one-pass composite",
                    layout,
                    &[
                        entry(0, shade_buf.as_entire_binding()),
                        entry(1, material_buf.as_entire_binding()),
                        entry(2, finish_buf.as_entire_binding()),
                        entry(3, out_rgba8.as_entire_binding()),
                        entry(4, out_f32.as_entire_binding()),
                    ],
                );
                Some((pipeline, group, background))
            }
            (RenderPath::OnePass, None) => {
                return Err(crate::error::RenderError::Gpu(
                    "the one-pass path needs fragment lists, which this adapter lacks".into(),
                ));
            }
            (RenderPath::PerLayer, _) => None,
        };
        let occlusion = device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("layer fragments"),
            ty: wgpu::QueryType::Occlusion,
            count: 1,
        });
        let timestamps = r.timestamps.then(|| {
            device.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("stage times"),
                ty: wgpu::QueryType::Timestamp,
                count: 2 * STAGES,
            })
        });
        let buffer = |label, usage| {
            device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size: QUERY_BYTES,
                usage,
                mapped_at_creation: false,
            })
        };
        let query_resolve = buffer(
            "query resolve",
            wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
        );
        let query_read = buffer(
            "query read",
            wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        );
        let captures = capture.layers.then(|| {
            let rb = |label, bpp, aspect| TextureReadback::new(device, label, width, height, bpp, aspect);
            [
                rb("depth readback", 4, wgpu::TextureAspect::DepthOnly),
                rb("normal readback", 16, wgpu::TextureAspect::All),
                rb("mesh readback", 4, wgpu::TextureAspect::All),
                rb("colour readback", 16, wgpu::TextureAspect::All),
                rb("next readback", 4, wgpu::TextureAspect::All),
            ]
        });
        let lists = match (memory, &r.lists) {
            (Some(memory), Some(p)) => Some(FragmentLists::new(
                device,
                &r.queue,
                p,
                memory,
                width,
                height,
                scene.model.meshes.len() as u32,
                per_layer,
            )),
            _ => None,
        };
        Ok(Frame {
            r,
            scene,
            geometry,
            constants,
            labels,
            width,
            height,
            pixels,
            depth,
            depth_views,
            priority_view: view(&priority),
            g_normal,
            g_mesh,
            normal_view,
            mesh_view,
            layer_out,
            next_out,
            accum,
            out_rgba8,
            out_f32,
            frame_groups,
            layer_groups,
            shade_groups,
            finish_group,
            shade_pipeline,
            one_pass,
            occlusion,
            timestamps,
            query_resolve,
            query_read,
            captures,
            capture,
            lists,
        })
    }

    pub fn encoder(&self) -> wgpu::CommandEncoder {
        self.r.device.create_command_encoder(&Default::default())
    }

    /// The priority depth buffer, cleared to the far plane and discarded after the pass:
    /// only the pass itself tests against it.
    fn priority_depth(&self) -> Option<wgpu::RenderPassDepthStencilAttachment<'_>> {
        Some(wgpu::RenderPassDepthStencilAttachment {
            view: &self.priority_view,
            depth_ops: Some(wgpu::Operations {
                load: wgpu::LoadOp::Clear(1.0),
                store: wgpu::StoreOp::Discard,
            }),
            stencil_ops: None,
        })
    }

    fn render_timestamps(&self, stage: Stage) -> Option<wgpu::RenderPassTimestampWrites<'_>> {
        self.timestamps.as_ref().map(|q| wgpu::RenderPassTimestampWrites {
            query_set: q,
            beginning_of_pass_write_index: Some(2 * stage as u32),
            end_of_pass_write_index: Some(2 * stage as u32 + 1),
        })
    }

    fn compute_timestamps(&self, stage: Stage) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        self.timestamps.as_ref().map(|q| wgpu::ComputePassTimestampWrites {
            query_set: q,
            beginning_of_pass_write_index: Some(2 * stage as u32),
            end_of_pass_write_index: Some(2 * stage as u32 + 1),
        })
    }

    fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_vertex_buffer(0, self.geometry.vertices.slice(..));
        pass.set_index_buffer(self.geometry.indices.slice(..), wgpu::IndexFormat::Uint32);
        for (mesh, _) in self.scene.visible_meshes() {
            let (first, count, base) = self.geometry.ranges[mesh];
            // The instance index carries the mesh id to the shader.
            pass.draw_indexed(first..first + count, base, mesh as u32..mesh as u32 + 1);
        }
        if let Some((vertices, indices)) = &self.labels {
            pass.set_vertex_buffer(0, vertices.slice(..));
            pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
            for (i, l) in self.scene.labels.iter().enumerate() {
                let first = 6 * i as u32;
                pass.draw_indexed(first..first + 6, 0, l.mesh..l.mesh + 1);
            }
        }
    }

    /// Depth-only pass: the nearest fragment deeper than layer k − 1, counted by the
    /// occlusion query.
    pub fn peel(&self, encoder: &mut wgpu::CommandEncoder, k: u32) {
        let p = (k % 2) as usize;
        // Fragment lists write the same depth buffer from their layer k, and need no count.
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some(if self.lists.is_some() {
                "layer depth from lists"
            } else {
                "peel"
            }),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.depth_views[p],
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Store,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: self.render_timestamps(Stage::Peel),
            occlusion_query_set: self.lists.is_none().then_some(&self.occlusion),
            multiview_mask: None,
        });
        if let Some(lists) = &self.lists {
            pass.set_pipeline(&self.list_pipelines().depth);
            pass.set_bind_group(1, &lists.group, &[]);
            pass.draw(0..3, 0..1);
            return;
        }
        pass.set_pipeline(&self.r.peel[(k > 0) as usize]);
        pass.set_bind_group(0, &self.frame_groups[p], &[]);
        pass.begin_occlusion_query(0);
        self.draw(&mut pass);
        pass.end_occlusion_query();
    }

    /// Picks each pixel's representative among the coincident fragments of layer k and
    /// writes its normal and mesh id.
    pub fn resolve(&self, encoder: &mut wgpu::CommandEncoder, k: u32) {
        let p = (k % 2) as usize;
        let clear = wgpu::Operations {
            load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
            store: wgpu::StoreOp::Store,
        };
        let target = |view| {
            Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target: None,
                ops: clear,
            })
        };
        if let Some(lists) = &self.lists {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("layer surface from lists"),
                color_attachments: &[target(&self.normal_view), target(&self.mesh_view)],
                depth_stencil_attachment: None,
                timestamp_writes: self.render_timestamps(Stage::Resolve),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.list_pipelines().surface);
            pass.set_bind_group(1, &lists.group, &[]);
            pass.draw(0..3, 0..1);
            return;
        }
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("resolve"),
            color_attachments: &[target(&self.normal_view), target(&self.mesh_view)],
            depth_stencil_attachment: self.priority_depth(),
            timestamp_writes: self.render_timestamps(Stage::Resolve),
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&self.r.resolve[(k > 0) as usize]);
        pass.set_bind_group(0, &self.frame_groups[p], &[]);
        pass.set_bind_group(1, &self.layer_groups[p], &[]);
        self.draw(&mut pass);
    }

    fn list_pipelines(&self) -> &super::list::ListPipelines {
        self.r
            .lists
            .as_ref()
            .expect("a frame has lists only where the renderer compiled them")
    }

    /// The fragment-list strategy's single geometry pass, then (per-layer path) its
    /// per-pixel sort or (one-pass path) the one-pass composite; the lists' summary (and
    /// with slots, the tiles without fragments and the background) is copied for reading
    /// after the submission.
    pub fn collect(&self, encoder: &mut wgpu::CommandEncoder) {
        let Some(lists) = &self.lists else { return };
        lists.clear(encoder);
        {
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("collect fragments"),
                color_attachments: &[],
                depth_stencil_attachment: self.priority_depth(),
                timestamp_writes: self.render_timestamps(Stage::Collect),
                occlusion_query_set: None,
                multiview_mask: None,
            });
            let pipelines = self.list_pipelines();
            let labels = self.constants.labels as usize;
            pass.set_pipeline(if lists.has_slots() {
                &pipelines.collect_slots[labels]
            } else {
                &pipelines.collect[labels]
            });
            pass.set_bind_group(0, &self.frame_groups[0], &[]);
            pass.set_bind_group(1, &lists.group, &[]);
            self.draw(&mut pass);
        }
        if let Some((pipeline, group, background)) = &self.one_pass {
            if let (Some(args), Some(background)) = (lists.tile_dispatches(), background) {
                // Slots: the tiles with fragments are listed, and the composite dispatched
                // over them.
                {
                    let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("list tiles"),
                        timestamp_writes: self.compute_timestamps(Stage::Sort),
                    });
                    lists.list_tiles(self.list_pipelines(), &mut pass);
                }
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("one-pass composite"),
                    timestamp_writes: self.compute_timestamps(Stage::OnePass),
                });
                pass.set_bind_group(0, group, &[]);
                pass.set_bind_group(1, &lists.group, &[]);
                pass.set_pipeline(pipeline);
                pass.dispatch_workgroups_indirect(args, 0);
                // The background, once; the host writes it over the tiles without
                // fragments (FragmentLists::fill_empty_tiles).
                pass.set_pipeline(background);
                pass.dispatch_workgroups(1, 1, 1);
            } else {
                let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                    label: Some("one-pass composite"),
                    timestamp_writes: self.compute_timestamps(Stage::OnePass),
                });
                pass.set_pipeline(pipeline);
                pass.set_bind_group(0, group, &[]);
                pass.set_bind_group(1, &lists.group, &[]);
                pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
            }
        } else {
            let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("sort fragments"),
                timestamp_writes: self.compute_timestamps(Stage::Sort),
            });
            lists.sort(self.list_pipelines(), &mut pass);
        }
        lists.copy_summary(encoder);
    }

    /// Shades layer k and composites it under the accumulated image.
    pub fn shade(&self, encoder: &mut wgpu::CommandEncoder, k: u32) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("shade"),
            timestamp_writes: self.compute_timestamps(Stage::Shade),
        });
        let Some(pipeline) = &self.shade_pipeline else {
            unreachable!("the one-pass path shades no layer")
        };
        pass.set_pipeline(pipeline);
        pass.set_bind_group(0, &self.shade_groups[(k % 2) as usize], &[]);
        pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
    }

    /// Blends over the background and packs RGBA8 (and keeps f32 if captured).
    pub fn finish(&self, encoder: &mut wgpu::CommandEncoder) {
        let mut pass = encoder.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("finish"),
            timestamp_writes: self.compute_timestamps(Stage::Finish),
        });
        pass.set_pipeline(&self.r.finish[self.capture.composite_f32 as usize]);
        pass.set_bind_group(0, &self.finish_group, &[]);
        pass.dispatch_workgroups(self.width.div_ceil(8), self.height.div_ceil(8), 1);
    }

    /// Copies layer k (its depth is in depth[k % 2]) into the capture buffers.
    pub fn copy_layer(&self, encoder: &mut wgpu::CommandEncoder, k: u32) {
        if let Some(c) = &self.captures {
            c[0].copy_from(encoder, &self.depth[(k % 2) as usize]);
            c[1].copy_from(encoder, &self.g_normal);
            c[2].copy_from(encoder, &self.g_mesh);
            c[3].copy_from(encoder, &self.layer_out);
            c[4].copy_from(encoder, &self.next_out);
        }
    }

    /// Copies the composite into new mappable buffers: RGBA8, and f32 if captured.
    pub fn copy_composite(&self, encoder: &mut wgpu::CommandEncoder) -> (wgpu::Buffer, Option<wgpu::Buffer>) {
        let read = |label, size| {
            self.r.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
                mapped_at_creation: false,
            })
        };
        let rgba8 = read("composite read", self.pixels * 4);
        encoder.copy_buffer_to_buffer(&self.out_rgba8, 0, &rgba8, 0, self.pixels * 4);
        let f32s = self.capture.composite_f32.then(|| {
            let b = read("composite f32 read", self.pixels * 16);
            encoder.copy_buffer_to_buffer(&self.out_f32, 0, &b, 0, self.pixels * 16);
            b
        });
        (rgba8, f32s)
    }

    /// Ends `encoder` with the query resolves, submits it, waits, and returns the
    /// occlusion count of the last peel pass. `stages` are the passes it recorded
    /// (their GPU time is added to `times`); `extra` buffers are mapped in the same wait.
    pub fn submit(
        &self,
        mut encoder: wgpu::CommandEncoder,
        stages: &[Stage],
        extra: &[&wgpu::Buffer],
        times: &mut GpuStageTimes,
    ) -> Result<u64> {
        // Fragment lists run no occlusion query (they know their layer counts).
        if self.lists.is_none() {
            encoder.resolve_query_set(&self.occlusion, 0..1, &self.query_resolve, 0);
        }
        if let Some(q) = &self.timestamps {
            for &s in stages {
                let b = 2 * s as u32;
                encoder.resolve_query_set(q, b..b + 2, &self.query_resolve, SLOT * (1 + s as u64));
            }
        }
        encoder.copy_buffer_to_buffer(&self.query_resolve, 0, &self.query_read, 0, QUERY_BYTES);
        self.r.queue.submit([encoder.finish()]);
        let mut all = vec![&self.query_read];
        all.extend_from_slice(extra);
        map_all(&self.r.device, &all)?;
        let bytes = read_buffer(&self.query_read)?;
        let q: &[u64] = bytemuck::cast_slice(&bytes);
        if self.timestamps.is_some() {
            let period = self.r.queue.get_timestamp_period() as f64;
            for &s in stages {
                let b = (SLOT / 8) as usize * (1 + s as usize);
                let ms = q[b + 1].saturating_sub(q[b]) as f64 * period / 1e6;
                match s {
                    Stage::Peel => times.peel_ms += ms,
                    Stage::Resolve => times.resolve_ms += ms,
                    Stage::Shade => times.shade_ms += ms,
                    Stage::Finish => times.finish_ms += ms,
                    Stage::Collect => times.collect_ms += ms,
                    Stage::Sort => times.sort_ms += ms,
                    Stage::OnePass => times.one_pass_ms += ms,
                }
            }
        }
        Ok(q[0])
    }

    /// The capture buffers to map with a layer's submission.
    pub fn capture_buffers(&self) -> Vec<&wgpu::Buffer> {
        self.captures.iter().flat_map(|c| c.iter().map(|r| &r.buffer)).collect()
    }

    /// Reads the mapped capture buffers into a layer.
    pub fn read_layer(&self) -> Result<Option<Layer>> {
        let Some(c) = &self.captures else { return Ok(None) };
        let mesh: Vec<u32> = bytemuck::pod_collect_to_vec(&c[2].read()?);
        let mut depth: Vec<f32> = bytemuck::pod_collect_to_vec(&c[0].read()?);
        let normal4: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&c[1].read()?);
        let rgba: Vec<[f32; 4]> = bytemuck::pod_collect_to_vec(&c[3].read()?);
        let next: Vec<f32> = bytemuck::pod_collect_to_vec(&c[4].read()?);
        // Empty pixels hold the depth clear value 1; the stack's convention is 0.
        for (d, m) in depth.iter_mut().zip(&mesh) {
            if *m == NO_SAMPLE {
                *d = 0.0;
            }
        }
        Ok(Some(Layer {
            depth,
            mesh,
            normal: normal4.into_iter().map(|n| [n[0], n[1], n[2]]).collect(),
            rgba,
            next,
        }))
    }
}
