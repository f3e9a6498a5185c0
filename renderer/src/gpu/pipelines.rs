//! Opening the device and compiling the pipelines: the fixed ones in
//! [`GpuRenderer::new`], the shading variants on first use.

use super::*;

pub(super) fn texture_entry(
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

pub(super) fn storage_texture_entry(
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

pub(super) fn buffer_entry(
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
            shade: Mutex::new(Lru::new(SHADE_CACHE)),
            finish,
            geometry: Mutex::new(Lru::new(GEOMETRY_CACHE)),
            lists,
            pool: memory::Kept::new(),
            pool_bound,
            slots: memory::Kept::new(),
            slot_bound,
            slots_per_pixel: AtomicU32::new(SLOTS_PER_PIXEL),
            slot_hints: Mutex::new(Lru::new(SLOT_HINTS)),
        })
    }

    /// The shade pipeline of `plan`, compiled on first use and cached by structure (the
    /// least recently used of more than `SHADE_CACHE` variants is dropped). A variant
    /// that fails to compile is an error and is not cached.
    pub(super) fn shade_pipeline(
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
        if let Some(p) = cache.get(&key) {
            return Ok(p.clone());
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
        cache.insert(key, pipeline.clone());
        Ok(pipeline)
    }
}
