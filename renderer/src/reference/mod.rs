//! The exact CPU reference: ray casting with a BVH, every intersection per pixel,
//! sorted front to back and grouped into samples by the same rule the GPU peels by.
//!
//! It shares no code with the GPU path except the scene (camera, materials) and the
//! Rust mirrors of shading and compositing, so the two are independent oracles for
//! each other. It is also how the platform answers "what exactly is under this
//! pixel" (ground truth for gauge figures and depth questions): [`Reference::samples`].

mod bvh;

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

use glam::DVec3;
use rayon::prelude::*;

pub use bvh::{Bvh, Hit, Triangle};

use crate::composite::{Accum, quantize};
use crate::effects::cues::Neighbours;
use crate::effects::plan::SampleInputs;
use crate::error::{RenderError, Result};
use crate::labels::PlacedLabel;
use crate::layers::{DEPTH_MERGE_EPSILON, Layer, LayerStack, LayerStats, MAX_STACK_BYTES, NO_NEXT};
use crate::scene::Scene;

/// Below this squared length an interpolated normal is treated as vanished (opposite
/// vertex normals across a fold) and the triangle's own normal is used; the shader
/// uses the same threshold.
pub const VANISHED_NORMAL_LEN2: f64 = 1e-12;

/// One sample along a ray: a group of coincident hits.
#[derive(Clone, Copy, Debug)]
pub struct Sample {
    /// Normalised depth of the group's nearest hit.
    pub depth: f64,
    /// View depth (distance along the view direction) of that hit.
    pub view_depth: f64,
    /// Representative hit: lowest mesh index, then lowest triangle index in the group.
    pub mesh: u32,
    pub triangle: u32,
    /// View-space point of the representative hit.
    pub view_pos: DVec3,
    /// Unit view-space normal as modelled (interpolated vertex normals).
    pub normal: DVec3,
    /// How many hits were merged into this sample (2 for a shared face).
    pub hits: u32,
    /// Glyph coverage where the sample is on a label (in (0, 1]); 1 on the model.
    pub coverage: f32,
}

/// A point on the model's surface under a pixel ([`Reference::surface_at`]).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SurfacePoint {
    /// In the model's coordinates (as in the OBJ file).
    pub position: [f64; 3],
    /// The unit surface normal there, as modelled, in the model's coordinates.
    pub normal: [f64; 3],
    /// The mesh (OBJ object or group) hit.
    pub mesh: String,
    /// The length one pixel on screen spans there, in model units.
    pub model_units_per_pixel: f64,
}

pub struct Reference<'a> {
    scene: &'a Scene,
    /// The model's triangles: the expensive part, shared by every scene of the same view
    /// ([`Reference::with_model_geometry`]).
    model: ModelGeometry,
    /// The labels' triangles (two per label), indexed after the model's.
    labels: Geometry,
}

/// A reference's model geometry (view-space triangles and their BVH), detached from its
/// scene: keep it to make references for other scenes of the same view (other methods,
/// other labels) without building the BVH again.
#[derive(Clone)]
pub struct ModelGeometry {
    geometry: Arc<Geometry>,
    view: ViewKey,
}

/// What the model geometry depends on: the model, the camera and which meshes are drawn.
#[derive(Clone)]
struct ViewKey {
    model: Arc<crate::geometry::Model>,
    model_view: glam::DMat4,
    projection: glam::DMat4,
    clip: (f64, f64),
    size: (u32, u32),
    visible: Vec<bool>,
}

impl ViewKey {
    fn of(scene: &Scene) -> ViewKey {
        let cam = &scene.camera;
        ViewKey {
            model: scene.model.clone(),
            model_view: cam.model_view(),
            projection: cam.projection_matrix,
            clip: (cam.near, cam.far),
            size: (cam.width, cam.height),
            visible: scene.materials[..scene.model.meshes.len()]
                .iter()
                .map(|m| m.visible)
                .collect(),
        }
    }

    fn same(&self, other: &ViewKey) -> bool {
        Arc::ptr_eq(&self.model, &other.model)
            && self.model_view == other.model_view
            && self.projection == other.projection
            && self.clip == other.clip
            && self.size == other.size
            && self.visible == other.visible
    }
}

/// Triangles in view space with what a hit on them needs.
struct Geometry {
    tris: Vec<Triangle>,
    /// View-space unit vertex normals per triangle.
    normals: Vec<[DVec3; 3]>,
    /// Atlas coordinates of label triangles' vertices (None for the model's).
    uvs: Vec<Option<[[f64; 2]; 3]>>,
    bvh: Bvh,
}

impl Geometry {
    fn new(tris: Vec<Triangle>, normals: Vec<[DVec3; 3]>, uvs: Vec<Option<[[f64; 2]; 3]>>) -> Geometry {
        let bvh = Bvh::build(&tris);
        Geometry {
            tris,
            normals,
            uvs,
            bvh,
        }
    }

    /// The scene's visible meshes in view space.
    fn of_model(scene: &Scene) -> Geometry {
        // Stored positions are relative to the model's origin (geometry::Model).
        let mv = scene.camera.model_view() * scene.model.origin_matrix();
        let normal_matrix = scene.camera.normal_matrix();
        let mut tris = Vec::with_capacity(scene.model.triangle_count());
        let mut normals = Vec::with_capacity(tris.capacity());
        for (mesh_index, mesh) in scene.visible_meshes() {
            for (prim, t) in mesh.triangles.iter().enumerate() {
                let v = t.map(|i| mv.transform_point3(DVec3::from(mesh.positions[i as usize].map(f64::from))));
                let n = t.map(|i| {
                    (normal_matrix * DVec3::from(mesh.normals[i as usize].map(f64::from)))
                        .try_normalize()
                        .unwrap_or(DVec3::Z)
                });
                tris.push(Triangle {
                    v,
                    mesh: mesh_index as u32,
                    prim: prim as u32,
                });
                normals.push(n);
            }
        }
        let uvs = vec![None; tris.len()];
        Geometry::new(tris, normals, uvs)
    }

    /// The scene's labels in view space.
    fn of_labels(scene: &Scene) -> Geometry {
        let mv = scene.camera.model_view();
        let normal_matrix = scene.camera.normal_matrix();
        let (mut tris, mut normals, mut uvs) = (Vec::new(), Vec::new(), Vec::new());
        for label in &scene.labels {
            let n = (normal_matrix * DVec3::from(label.normal))
                .try_normalize()
                .unwrap_or(DVec3::Z);
            for (prim, t) in PlacedLabel::TRIANGLES.iter().enumerate() {
                tris.push(Triangle {
                    v: t.map(|i| mv.transform_point3(DVec3::from(label.corners[i]))),
                    mesh: label.mesh,
                    prim: prim as u32,
                });
                normals.push([n; 3]);
                uvs.push(Some(t.map(|i| label.uv[i])));
            }
        }
        Geometry::new(tris, normals, uvs)
    }
}

/// A rectangle of pixels, `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelRect {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
}

impl PixelRect {
    pub fn width(&self) -> usize {
        self.x1.saturating_sub(self.x0) as usize
    }
    pub fn height(&self) -> usize {
        self.y1.saturating_sub(self.y0) as usize
    }
    /// The rectangle grown by `by` pixels on every side, within a `w` × `h` image.
    pub fn grown(&self, by: u32, w: u32, h: u32) -> PixelRect {
        PixelRect {
            x0: self.x0.saturating_sub(by),
            y0: self.y0.saturating_sub(by),
            x1: (self.x1 + by).min(w),
            y1: (self.y1 + by).min(h),
        }
    }
}

/// One sample's geometry as the stack stores it.
struct LayerPixel {
    depth: f32,
    next: f32,
    mesh: u32,
    normal: [f32; 3],
    coverage: f32,
}

/// A pixel's four neighbours in `layer` (left, right, up, down), by the rule of
/// `effects::cues::Neighbours`: clamped to the image; a hole has the centre's normal
/// and depth 1.
fn neighbours_of(layer: &Layer, w: usize, h: usize, x: usize, y: usize, centre: DVec3) -> Neighbours {
    let at = |qx: usize, qy: usize| {
        let j = qy * w + qx;
        if layer.covered(j) {
            (DVec3::from(layer.normal[j].map(f64::from)), layer.depth[j] as f64)
        } else {
            (centre, 1.0)
        }
    };
    let pts = [
        at(x.saturating_sub(1), y),
        at((x + 1).min(w - 1), y),
        at(x, y.saturating_sub(1)),
        at(x, (y + 1).min(h - 1)),
    ];
    Neighbours {
        normal: pts.map(|p| p.0),
        depth: pts.map(|p| p.1),
    }
}

/// Result of a reference render.
pub struct ReferenceImage {
    pub stack: LayerStack,
    /// Straight RGBA after compositing the budgeted layers over the background.
    pub composite: Vec<[f32; 4]>,
    pub composite_rgba8: Vec<u8>,
    pub stats: LayerStats,
    /// Wall time of casting every ray and shading every sample.
    pub cast_ms: f64,
}

impl<'a> Reference<'a> {
    pub fn new(scene: &'a Scene) -> Reference<'a> {
        Reference {
            scene,
            model: ModelGeometry {
                geometry: Arc::new(Geometry::of_model(scene)),
                view: ViewKey::of(scene),
            },
            labels: Geometry::of_labels(scene),
        }
    }

    /// A reference for `scene` with model geometry made earlier (by
    /// [`Reference::model_geometry`]): for another method, opacity, shading, layer budget
    /// or other labels of the same view. Refuses a scene whose model, camera or visible
    /// meshes differ, since those are what the geometry holds; the labels are `scene`'s.
    pub fn with_model_geometry(scene: &'a Scene, model: &ModelGeometry) -> Result<Reference<'a>> {
        if !model.view.same(&ViewKey::of(scene)) {
            return Err(RenderError::Limit(
                "model geometry can only be reused for a scene of the same model, camera and visible meshes".into(),
            ));
        }
        Ok(Reference {
            scene,
            model: model.clone(),
            labels: Geometry::of_labels(scene),
        })
    }

    /// This reference's model geometry, for [`Reference::with_model_geometry`].
    pub fn model_geometry(&self) -> ModelGeometry {
        self.model.clone()
    }

    /// [`Reference::with_model_geometry`] with this reference's geometry.
    pub fn rebind<'b>(&self, scene: &'b Scene) -> Result<Reference<'b>> {
        Reference::with_model_geometry(scene, &self.model)
    }

    /// Calls `on_hit` for every hit on the model and the labels within [t_min, t_max];
    /// a label's triangle index counts on from the model's.
    fn for_each_hit(&self, origin: DVec3, dir: DVec3, t_min: f64, t_max: f64, mut on_hit: impl FnMut(Hit)) {
        let (m, l) = (&*self.model.geometry, &self.labels);
        m.bvh.for_each_hit(&m.tris, origin, dir, t_min, t_max, &mut on_hit);
        let offset = m.tris.len() as u32;
        l.bvh.for_each_hit(&l.tris, origin, dir, t_min, t_max, |h| {
            on_hit(Hit {
                triangle: h.triangle + offset,
                ..h
            })
        });
    }

    /// The triangle of a hit's index, its vertex normals and its atlas coordinates.
    fn triangle(&self, i: u32) -> (&Triangle, &[DVec3; 3], &Option<[[f64; 2]; 3]>) {
        let m = &*self.model.geometry;
        let (g, k) = match (i as usize).checked_sub(m.tris.len()) {
            Some(k) => (&self.labels, k),
            None => (m, i as usize),
        };
        (&g.tris[k], &g.normals[k], &g.uvs[k])
    }

    /// Every sample along the ray through continuous pixel coordinate (x, y), front to
    /// back (pixel centres are at +0.5).
    pub fn samples(&self, x: f64, y: f64) -> Vec<Sample> {
        self.samples_of(x, y, true)
    }

    /// [`Reference::samples`], with the labels left out when `labels` is false: the same
    /// scene as if it had none (the model's samples are the same either way, since a
    /// label only adds samples of its own).
    pub fn samples_of(&self, x: f64, y: f64, labels: bool) -> Vec<Sample> {
        let cam = &self.scene.camera;
        let (origin, dir) = cam.ray(x, y);
        let on_top = self.scene.labels_on_top();
        // (normalised depth, view depth, hit)
        let mut hits: Vec<(f64, f64, Hit)> = Vec::new();
        // [near, far): a hit exactly at the far plane has normalised depth 1, which the
        // GPU's depth buffer (cleared to 1, test `Less`) cannot hold either.
        // A hit on a label texel without ink is no surface.
        self.for_each_hit(origin, dir, cam.near, cam.far, |h| {
            let label = self.scene.is_label(self.triangle(h.triangle).0.mesh);
            if h.t < cam.far && (labels || !label) && self.coverage(&h) > 0.0 {
                // Labels without a depth test lie in front of everything (the shader
                // gives their fragments depth 0 too).
                if on_top && label {
                    hits.push((0.0, cam.near, h))
                } else {
                    hits.push((cam.normalized_depth(h.t), h.t, h))
                }
            }
        });
        let key = |h: &Hit| {
            let t = self.triangle(h.triangle).0;
            (t.mesh, t.prim)
        };
        hits.sort_by(|a, b| a.0.total_cmp(&b.0).then(key(&a.2).cmp(&key(&b.2))));
        let eps = DEPTH_MERGE_EPSILON as f64;
        let mut samples = Vec::new();
        let mut i = 0;
        while i < hits.len() {
            // A group runs from its nearest hit to every hit within eps of it.
            let d0 = hits[i].0;
            let mut j = i + 1;
            while j < hits.len() && hits[j].0 <= d0 + eps {
                j += 1;
            }
            let rep = hits[i..j]
                .iter()
                .map(|h| &h.2)
                .min_by_key(|h| key(h))
                .expect("non-empty group");
            samples.push(self.sample(rep, d0, hits[i].1, origin + dir * rep.t, (j - i) as u32));
            i = j;
        }
        samples
    }

    /// The model's nearest surface under continuous pixel coordinate (x, y), in the
    /// model's own coordinates (as a label's `position` is written), or `None` where the
    /// ray meets no visible mesh. Labels are looked through: a label is placed on the
    /// model, never on another label. What the studio places a clicked label with.
    pub fn surface_at(&self, x: f64, y: f64) -> Option<SurfacePoint> {
        let [w, h] = [f64::from(self.scene.width()), f64::from(self.scene.height())];
        if !(x.is_finite() && y.is_finite() && (0.0..=w).contains(&x) && (0.0..=h).contains(&y)) {
            return None;
        }
        let s = self.samples_of(x, y, false).into_iter().next()?;
        let cam = &self.scene.camera;
        let to_model = cam.model_view().inverse();
        // One pixel's step on screen at the hit's depth, in model units: the scale of
        // a label's height (perspective shrinks it with distance, orthographic not).
        let next = cam.view_position(x, y + 1.0, s.view_depth);
        let pixel = to_model.transform_vector3(next - s.view_pos).length();
        let normal = (cam.normal_matrix().inverse() * s.normal)
            .try_normalize()
            .unwrap_or(DVec3::Z);
        let mesh = &self.scene.model.meshes[s.mesh as usize];
        Some(SurfacePoint {
            position: to_model.transform_point3(s.view_pos).into(),
            normal: normal.into(),
            mesh: mesh.name.clone(),
            model_units_per_pixel: pixel,
        })
    }

    fn sample(&self, hit: &Hit, depth: f64, view_depth: f64, view_pos: DVec3, merged: u32) -> Sample {
        let (tri, &[n0, n1, n2], _) = self.triangle(hit.triangle);
        let n = n0 * hit.bary[0] + n1 * hit.bary[1] + n2 * hit.bary[2];
        let normal = if n.length_squared() < VANISHED_NORMAL_LEN2 {
            // The triangle's own normal by its winding.
            (tri.v[1] - tri.v[0])
                .cross(tri.v[2] - tri.v[0])
                .try_normalize()
                .unwrap_or(DVec3::Z)
        } else {
            n.normalize()
        };
        Sample {
            depth,
            view_depth,
            mesh: tri.mesh,
            triangle: tri.prim,
            view_pos,
            normal,
            hits: merged,
            coverage: self.coverage(hit),
        }
    }

    /// The glyph coverage of label mesh `mesh` under pixel coordinate (x, y), whatever
    /// lies in front of or behind it: 0 where the ray misses the label or hits it
    /// where it has no ink. Which pixels a label's letters cover, independently of
    /// whether they are seen.
    pub fn label_coverage(&self, x: f64, y: f64, mesh: u32) -> f32 {
        let cam = &self.scene.camera;
        let (origin, dir) = cam.ray(x, y);
        let mut best: Option<(f64, f32)> = None;
        self.for_each_hit(origin, dir, cam.near, cam.far, |h| {
            if self.triangle(h.triangle).0.mesh == mesh && best.is_none_or(|b| h.t < b.0) {
                best = Some((h.t, self.coverage(&h)));
            }
        });
        best.map_or(0.0, |b| b.1)
    }

    /// Glyph coverage at a hit: the atlas texel under its interpolated uv on a label,
    /// 1 on the model.
    fn coverage(&self, hit: &Hit) -> f32 {
        match self.triangle(hit.triangle).2 {
            None => 1.0,
            Some([a, b, c]) => {
                let w = hit.bary;
                let uv = [0, 1].map(|k| a[k] * w[0] + b[k] * w[1] + c[k] * w[2]);
                self.scene.atlas.coverage_at(uv)
            }
        }
    }

    /// Renders the whole image: the layer stack up to the scene's layer budget and the
    /// composite of those layers. Refuses (rather than exhausting memory) a stack larger
    /// than [`MAX_STACK_BYTES`].
    pub fn render(&self) -> Result<ReferenceImage> {
        let full = PixelRect {
            x0: 0,
            y0: 0,
            x1: self.scene.width(),
            y1: self.scene.height(),
        };
        self.render_rect(full, true)
    }

    /// The composite of the pixels in `rect` (row by row), exactly as [`Reference::render`]
    /// gives them, with the labels left out when `labels` is false. Costs rays for the
    /// rectangle and a one-pixel ring around it only (the ring for the cues that read
    /// neighbours): this is how a study's generator measures what a label looks like in
    /// each method without rendering whole images.
    pub fn composite_window(&self, rect: PixelRect, labels: bool) -> Result<Vec<[f32; 4]>> {
        let (iw, ih) = (self.scene.width(), self.scene.height());
        let rect = PixelRect {
            x0: rect.x0.min(iw),
            y0: rect.y0.min(ih),
            x1: rect.x1.min(iw),
            y1: rect.y1.min(ih),
        };
        let ring = u32::from(self.scene.effects.needs_neighbours());
        let outer = rect.grown(ring, iw, ih);
        let img = self.render_rect(outer, labels)?;
        let ow = outer.width();
        let mut out = Vec::with_capacity(rect.width() * rect.height());
        for y in rect.y0..rect.y1 {
            let row = (y - outer.y0) as usize * ow;
            let from = row + (rect.x0 - outer.x0) as usize;
            out.extend_from_slice(&img.composite[from..from + rect.width()]);
        }
        Ok(out)
    }

    /// Renders the pixels of `rect` as an image of the rectangle's size. Neighbours are
    /// clamped to the rectangle, as they are to the image: exact for the whole image, and
    /// for a window's inner pixels ([`Reference::composite_window`]).
    fn render_rect(&self, rect: PixelRect, labels: bool) -> Result<ReferenceImage> {
        let scene = self.scene;
        let (w, h) = (rect.width(), rect.height());
        let budget = scene.layer_budget() as usize;
        let start = Instant::now();
        let stored = AtomicU64::new(0);
        let too_large = || {
            RenderError::Limit(format!(
                "the reference layer stack of this scene exceeds {} GiB; lower `size` or `layers.max`",
                MAX_STACK_BYTES >> 30
            ))
        };
        // Per pixel: its first `budget` samples, and how many it has.
        let rows: Vec<Vec<(Vec<LayerPixel>, usize)>> = (0..h)
            .into_par_iter()
            .map(|y| {
                let mut row = Vec::with_capacity(w);
                for x in 0..w {
                    let (px, py) = ((rect.x0 as usize + x) as f64, (rect.y0 as usize + y) as f64);
                    let samples = self.samples_of(px + 0.5, py + 0.5, labels);
                    // The next sample may lie beyond the budget; its distance is still known.
                    let kept: Vec<LayerPixel> = (0..samples.len().min(budget))
                        .map(|k| LayerPixel {
                            depth: samples[k].depth as f32,
                            next: samples
                                .get(k + 1)
                                .map_or(NO_NEXT, |n| (n.depth - samples[k].depth) as f32),
                            mesh: samples[k].mesh + 1,
                            normal: samples[k].normal.as_vec3().to_array(),
                            coverage: samples[k].coverage,
                        })
                        .collect();
                    let bytes = (kept.len() * std::mem::size_of::<LayerPixel>()) as u64;
                    if stored.fetch_add(bytes, Ordering::Relaxed) + bytes > MAX_STACK_BYTES {
                        return Err(too_large());
                    }
                    row.push((kept, samples.len()));
                }
                Ok(row)
            })
            .collect::<Result<_>>()?;

        let needed = rows.iter().flatten().map(|(_, n)| *n).max().unwrap_or(0);
        let rendered = needed.min(budget);
        if (rendered * w * h * (std::mem::size_of::<LayerPixel>() + 16)) as u64 > MAX_STACK_BYTES {
            return Err(too_large());
        }
        let mut layers = vec![Layer::empty(w * h); rendered];
        // Glyph coverage per layer and pixel (labels only; 1 elsewhere).
        let mut coverage = vec![vec![1.0f32; w * h]; rendered];
        for (i, (kept, _)) in rows.iter().flatten().enumerate() {
            for (k, p) in kept.iter().enumerate() {
                let l = &mut layers[k];
                l.depth[i] = p.depth;
                l.mesh[i] = p.mesh;
                l.normal[i] = p.normal;
                l.next[i] = p.next;
                coverage[k][i] = p.coverage;
            }
        }
        drop(rows);
        // Shading needs the whole layer (curvature reads neighbours) and, per pixel, the
        // opacity accumulated in front (Bruckner), so it runs after casting.
        let shaded: Vec<(Vec<[f32; 4]>, [f32; 4])> = (0..w * h)
            .into_par_iter()
            .map(|i| self.shade_pixel(&layers, &coverage, rect, i))
            .collect();
        let mut composite = Vec::with_capacity(w * h);
        for (i, (rgba, c)) in shaded.into_iter().enumerate() {
            for (k, v) in rgba.into_iter().enumerate() {
                layers[k].rgba[i] = v;
            }
            composite.push(c);
        }
        let cast_ms = start.elapsed().as_secs_f64() * 1e3;
        let composite_rgba8 = composite.iter().flat_map(|c| c.map(|v| quantize(v as f64))).collect();
        Ok(ReferenceImage {
            stack: LayerStack {
                width: w as u32,
                height: h as u32,
                layers,
            },
            composite,
            composite_rgba8,
            stats: LayerStats {
                budget: budget as u32,
                rendered: rendered as u32,
                complete: needed <= budget,
                needed: Some(needed as u32),
            },
            cast_ms,
        })
    }

    /// Shades pixel `i` of every layer front to back: the layers' straight colours and
    /// opacities, and the composite over the background.
    fn shade_pixel(
        &self,
        layers: &[Layer],
        coverage: &[Vec<f32>],
        rect: PixelRect,
        i: usize,
    ) -> (Vec<[f32; 4]>, [f32; 4]) {
        let scene = self.scene;
        let plan = &scene.effects;
        let (w, h) = (rect.width(), rect.height());
        let (x, y) = (i % w, i / w);
        let (gx, gy) = (rect.x0 as usize + x, rect.y0 as usize + y);
        let neighbours = plan.needs_neighbours();
        let mut acc = Accum::EMPTY;
        let mut out = Vec::new();
        for (layer, coverage) in layers.iter().zip(coverage) {
            if !layer.covered(i) {
                break;
            }
            let normal = DVec3::from(layer.normal[i].map(f64::from));
            let depth = layer.depth[i] as f64;
            let (curv_normals, laplacian) = if neighbours {
                let nb = neighbours_of(layer, w, h, x, y, normal);
                SampleInputs::curvature_terms(normal, depth, &nb)
            } else {
                (0.0, 0.0)
            };
            // The eye direction at the pixel centre and layer depth, as the shader has it.
            let p = scene
                .camera
                .view_position(gx as f64 + 0.5, gy as f64 + 0.5, scene.camera.view_depth(depth));
            let m = &scene.materials[layer.mesh[i] as usize - 1];
            let s = SampleInputs {
                normal,
                eye: scene.camera.to_eye(p),
                depth,
                next: layer.next[i] as f64,
                accumulated: acc.alpha,
                curv_normals,
                laplacian,
                colour: m.colour,
                opacity: m.opacity,
                importance: m.importance,
                fixed_opacity: m.fixed_opacity,
                label_coverage: m.label.then_some(coverage[i] as f64),
            };
            let (c, a) = plan.sample(&s, &scene.lights);
            acc.under(c, a);
            out.push([c[0] as f32, c[1] as f32, c[2] as f32, a as f32]);
        }
        (out, acc.over_background(scene.background).map(|v| v as f32))
    }

    pub fn triangles(&self) -> usize {
        self.model.geometry.tris.len() + self.labels.tris.len()
    }
}
