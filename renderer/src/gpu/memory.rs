//! What a renderer keeps on the GPU between renders: models' geometry, the fragment
//! pool and slots, and which slot count served each model and size.

use super::*;

impl GpuRenderer {
    pub(super) fn geometry(&self, scene: &Scene) -> Result<(Arc<GpuGeometry>, bool)> {
        let key = scene.model.content_hash.clone();
        let mut cache = self.geometry.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(g) = cache.get(&key) {
            return Ok((g.clone(), true));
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
        let make = |label, bytes: &[u8], usage| filled_buffer(&self.device, &self.queue, label, bytes, usage);
        let g = Arc::new(GpuGeometry {
            vertices: make("vertices", bytemuck::cast_slice(&vertices), wgpu::BufferUsages::VERTEX),
            indices: make("indices", bytemuck::cast_slice(&indices), wgpu::BufferUsages::INDEX),
            ranges,
        });
        cache.insert(key, g.clone());
        Ok((g, false))
    }

    /// Slots per pixel that served a model at a size (0: too many, use the lists).
    pub(super) fn remember_slots(&self, key: (String, u32, u32), slots: u32) {
        // Bounded (`SLOT_HINTS`): models × sizes is small, but a server runs for weeks.
        self.slot_hints
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .insert(key, slots);
    }
}

/// A GPU buffer kept between renders (the fragment pool, the slots): a render takes it
/// if it holds what the render needs, else a new one is made; afterwards the larger of
/// the two is kept. So the memory grows to the largest scene rendered, once, and no
/// render waits for another to give a buffer back (it makes its own).
pub(super) struct Kept<B>(Mutex<Option<B>>);

/// What a kept buffer holds: nodes of the pool, slots of the slot arrays.
pub(super) trait Holds {
    fn holds(&self) -> u64;
}

impl Holds for list::Pool {
    fn holds(&self) -> u64 {
        self.nodes
    }
}

impl Holds for list::Slots {
    fn holds(&self) -> u64 {
        self.capacity
    }
}

impl<B: Holds> Kept<B> {
    pub(super) fn new() -> Kept<B> {
        Kept(Mutex::new(None))
    }

    /// The kept buffer if it holds `need`, else `make()`.
    pub(super) fn take(&self, need: u64, make: impl FnOnce() -> B) -> B {
        let kept = self.0.lock().unwrap_or_else(PoisonError::into_inner).take();
        match kept {
            Some(b) if b.holds() >= need => b,
            _ => make(),
        }
    }

    /// Keeps the larger of `buffer` and the one kept now.
    pub(super) fn keep_larger(&self, buffer: B) {
        let mut kept = self.0.lock().unwrap_or_else(PoisonError::into_inner);
        if kept.as_ref().is_none_or(|k| k.holds() < buffer.holds()) {
            *kept = Some(buffer);
        }
    }
}
