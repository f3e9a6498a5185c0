//! The render passes: the choice of strategy and path, the one-pass composite, and the
//! per-layer loop of peeling or lists.

use super::*;

impl GpuRenderer {
    /// Fragment lists where the spec allows them and they fit, else depth peeling.
    pub(super) fn render_with_strategy(&self, scene: &Scene, capture: Capture) -> Result<GpuImage> {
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

    /// Renders with fragment lists, growing the pool once to what the scene offered;
    /// `Ok(Err(why))` when the scene does not fit their bounds. The one-pass path first
    /// tries the pixels' slots.
    pub(super) fn render_with_lists(
        &self,
        scene: &Scene,
        capture: Capture,
    ) -> Result<std::result::Result<GpuImage, ListsUnfit>> {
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
    pub(super) fn render_in_slots(&self, scene: &Scene, capture: Capture) -> Result<Option<GpuImage>> {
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
            let capacity = pixels * want as u64;
            let slots = self.slots.take(capacity, || list::Slots::new(&self.device, capacity));
            // Nothing goes to the pool; it is bound only because the layout has it.
            let pool = self
                .pool
                .take(1, || list::Pool::new(&self.device, "fragment pool", 1, NODE_BYTES));
            let memory = list::ListMemory {
                pool: &pool,
                slots: Some((&slots, want)),
            };
            let outcome = self.render_one_pass(scene, capture, &memory);
            self.pool.keep_larger(pool);
            self.slots.keep_larger(slots);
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

    /// Renders with every fragment in the pool's lists, growing the pool once to what the
    /// scene offered.
    pub(super) fn render_into_pool(
        &self,
        scene: &Scene,
        capture: Capture,
        path: RenderPath,
    ) -> Result<std::result::Result<GpuImage, ListsUnfit>> {
        let pixels = scene.width() as u64 * scene.height() as u64;
        // A new pool's first guess: four fragments per pixel.
        let mut want = (pixels * 4).min(self.pool_bound);
        for _attempt in 0..2 {
            let pool = self.pool.take(want, || {
                list::Pool::new(&self.device, "fragment pool", want, NODE_BYTES)
            });
            let memory = list::ListMemory {
                pool: &pool,
                slots: None,
            };
            let outcome = match path {
                RenderPath::OnePass => self.render_one_pass(scene, capture, &memory),
                RenderPath::PerLayer => self.render_layers(scene, capture, Some(&memory)),
            };
            let held = pool.nodes;
            self.pool.keep_larger(pool);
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

    /// Errors for a size beyond this adapter's textures or storage bindings.
    pub(super) fn check_size(&self, w: u32, h: u32) -> Result<()> {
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

    /// The scene's size checked and its geometry on the GPU, with the upload's time
    /// (0 when the geometry was cached; nothing runs until the first submission, so
    /// this is the staging of buffers).
    fn checked_geometry(&self, scene: &Scene) -> Result<(Arc<GpuGeometry>, StageTimings)> {
        self.check_size(scene.width(), scene.height())?;
        let upload_start = Instant::now();
        let (geometry, cached) = self.geometry(scene)?;
        let upload_ms = if cached {
            0.0
        } else {
            upload_start.elapsed().as_secs_f64() * 1e3
        };
        Ok((
            geometry,
            StageTimings {
                upload_ms,
                ..StageTimings::default()
            },
        ))
    }

    /// The one-pass path: the fragment lists' geometry pass, then one compute pass that
    /// sorts, groups, shades and composites each pixel in registers (onepass.wgsl); one
    /// submission and one wait, with the composite and the lists' summary read back (and
    /// with slots, the tiles without fragments, which the host fills with the background).
    pub(super) fn render_one_pass(
        &self,
        scene: &Scene,
        capture: Capture,
        memory: &list::ListMemory<'_>,
    ) -> Result<Layered> {
        let (w, h) = (scene.width(), scene.height());
        let (geometry, mut timings) = self.checked_geometry(scene)?;
        let f = Frame::new(self, scene, &geometry, capture, Some(memory), RenderPath::OnePass)?;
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
    pub(super) fn render_layers(
        &self,
        scene: &Scene,
        capture: Capture,
        memory: Option<&list::ListMemory<'_>>,
    ) -> Result<Layered> {
        let (w, h) = (scene.width(), scene.height());
        let (geometry, mut timings) = self.checked_geometry(scene)?;
        let f = Frame::new(self, scene, &geometry, capture, memory, RenderPath::PerLayer)?;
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
pub(super) fn read_composite(
    rgba8: &wgpu::Buffer,
    f32s: Option<&wgpu::Buffer>,
) -> Result<(Vec<u8>, Option<Vec<[f32; 4]>>)> {
    let composite = match f32s {
        Some(b) => Some(bytemuck::pod_collect_to_vec::<u8, [f32; 4]>(&read_buffer(b)?)),
        None => None,
    };
    Ok((read_buffer(rgba8)?, composite))
}

/// A render's outcome: the image, or the lists' summary when they overflowed.
pub(super) enum Layered {
    Done(Box<GpuImage>),
    Overflow(ListSummary),
}

/// Why a scene cannot be rendered with fragment lists (then `auto` peels instead, and
/// says why in the manifest).
#[derive(Debug, thiserror::Error)]
pub(super) enum ListsUnfit {
    #[error("{adapter} lacks primitive_index, which fragment lists need to break ties as peeling does")]
    NoPrimitiveIndex { adapter: String },
    #[error("{pixels} pixels have more than {MAX_FRAGMENTS_PER_PIXEL} fragments (the most: {longest})")]
    TooDeep { pixels: u32, longest: u32 },
    #[error("the scene has {offered} fragments; the pool holds at most {bound} ({mib} MiB)")]
    PoolTooSmall { offered: u64, bound: u64, mib: u64 },
    #[error("the fragment pool overflowed again after growing to the scene's size")]
    OverflowedAgain,
}
