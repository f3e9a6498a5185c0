//! Triangle meshes as the renderer uses them: one [`Model`] per OBJ file, one
//! [`Mesh`] per OBJ object/group, every vertex with a finite unit normal.

mod normals;
mod obj;

pub use normals::{area_weighted_normals, normalize_or, triangle_normal};
pub use obj::{
    Ignored, MAX_OBJ_BYTES, MAX_TRIANGLES, MIN_STEPS_ACROSS, ObjLimits, load_obj, load_obj_bytes, load_obj_bytes_within,
};

/// One object/group of an OBJ file.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub name: String,
    pub positions: Vec<[f32; 3]>,
    /// Unit length, finite: computed (area-weighted) where the file has none.
    pub normals: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Whether the normals came from the file (`vn`) or were computed.
    pub normals_from_file: bool,
}

impl Mesh {
    /// Number of triangles whose area is zero (they never produce a fragment or a hit).
    pub fn degenerate_triangles(&self) -> usize {
        self.triangles
            .iter()
            .filter(|t| {
                let [a, b, c] = t.map(|i| self.positions[i as usize]);
                triangle_normal(a, b, c).is_none()
            })
            .count()
    }
}

/// Axis-aligned bounds in model coordinates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bounds {
    pub min: [f64; 3],
    pub max: [f64; 3],
}

/// A loaded model: its meshes and a content hash of the file it came from.
#[derive(Clone, Debug)]
pub struct Model {
    pub source: String,
    /// The point (model coordinates, f64) that the meshes' f32 positions are relative
    /// to: a vertex lies at `origin + position`. The loader recentres on the bounds'
    /// centre so that a model far from the origin keeps its detail in f32.
    pub origin: [f64; 3],
    pub meshes: Vec<Mesh>,
    /// blake3 of the file's bytes (hex), part of every scene's content hash.
    pub content_hash: String,
    /// What the file holds that the renderer does not use and the loader set aside
    /// (dangling texture or normal references, unusable colours, empty `usemtl`, faces
    /// of fewer than three vertices), each counted with its first line.
    pub ignored: Vec<obj::Ignored>,
}

impl Model {
    pub fn triangle_count(&self) -> usize {
        self.meshes.iter().map(|m| m.triangles.len()).sum()
    }

    pub fn vertex_count(&self) -> usize {
        self.meshes.iter().map(|m| m.positions.len()).sum()
    }

    pub fn mesh_index(&self, name: &str) -> Option<usize> {
        self.meshes.iter().position(|m| m.name == name)
    }

    /// A stored (relative) position in model coordinates.
    pub fn model_position(&self, p: [f32; 3]) -> [f64; 3] {
        [0, 1, 2].map(|k| self.origin[k] + p[k] as f64)
    }

    /// The matrix from stored positions to model coordinates (a translation by `origin`),
    /// to follow the camera's model-view on the meshes' vertices.
    pub fn origin_matrix(&self) -> glam::DMat4 {
        glam::DMat4::from_translation(glam::DVec3::from(self.origin))
    }

    /// Bounds over the vertices that triangles use, of all meshes (model coordinates).
    pub fn bounds(&self) -> Option<Bounds> {
        let mut min = [f64::INFINITY; 3];
        let mut max = [f64::NEG_INFINITY; 3];
        let mut any = false;
        for mesh in &self.meshes {
            for t in &mesh.triangles {
                for &i in t {
                    let p = self.model_position(mesh.positions[i as usize]);
                    for k in 0..3 {
                        min[k] = min[k].min(p[k]);
                        max[k] = max[k].max(p[k]);
                    }
                    any = true;
                }
            }
        }
        any.then_some(Bounds { min, max })
    }

    /// Centre of the bounds and the largest distance from it to a used vertex: the
    /// bounding sphere the view is fitted to.
    pub fn bounding_sphere(&self) -> ([f64; 3], f64) {
        let Some(b) = self.bounds() else {
            return ([0.0; 3], 1.0);
        };
        let c = [0, 1, 2].map(|k| 0.5 * (b.min[k] + b.max[k]));
        let mut r2: f64 = 0.0;
        for mesh in &self.meshes {
            for t in &mesh.triangles {
                for &i in t {
                    let p = self.model_position(mesh.positions[i as usize]);
                    let d2: f64 = (0..3).map(|k| (p[k] - c[k]).powi(2)).sum();
                    r2 = r2.max(d2);
                }
            }
        }
        (c, r2.sqrt())
    }
}
