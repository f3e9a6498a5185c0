//! A resolved scene: the validated spec with the model loaded, the view fitted,
//! defaults filled in and a content hash that names the stimulus.

use std::collections::HashMap;
use std::path::{Component, Path, PathBuf};
use std::sync::{Arc, Mutex, PoisonError};

use glam::DVec3;
use serde::Serialize;

use crate::camera::Camera;
use crate::effects::plan::EffectPlan;
use crate::error::{RenderError, Result};
use crate::geometry::{Model, load_obj};
use crate::labels::{LabelAtlas, PlacedLabel, layout};
use crate::spec::{DEFAULT_FOV_Y_DEG, Method, Projection, SceneSpec, default_lights, three_point_lights};

/// Colours of meshes without a colour of their own, by mesh index: a light neutral
/// for the first (outer) mesh and saturated, distinguishable hues for inner ones.
pub const PALETTE: [[f64; 3]; 6] = [
    [0.85, 0.85, 0.82],
    [0.86, 0.30, 0.26],
    [0.26, 0.52, 0.86],
    [0.35, 0.70, 0.30],
    [0.90, 0.62, 0.20],
    [0.60, 0.40, 0.80],
];

/// Most meshes a scene may draw: the GPU keys its coincident-surface tie-break on
/// `mesh / 65536` in a 32-bit depth buffer, which is exact below this count.
pub const MAX_MESHES: usize = 65_535;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Material {
    pub colour: [f64; 3],
    pub opacity: f64,
    /// `meshes.<name>.opacity` was given: this mesh keeps that opacity instead of the
    /// scene's opacity expression (e.g. an opaque inner structure in a ghosted shell).
    pub fixed_opacity: bool,
    /// A text label: its colour as is (not shaded), its opacity times the glyphs'
    /// coverage.
    pub label: bool,
    pub importance: f64,
    pub visible: bool,
}

/// A directional light with its direction normalised, in view space.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Light {
    pub direction: [f64; 3],
    /// Colour × intensity.
    pub radiance: [f64; 3],
}

#[derive(Clone, Debug)]
pub struct Scene {
    pub spec: SceneSpec,
    pub model: Arc<Model>,
    pub camera: Camera,
    /// One per mesh of the model, in model order, then one per label.
    pub materials: Vec<Material>,
    /// The labels, placed; label `i` is mesh `model.meshes.len() + i`.
    pub labels: Vec<PlacedLabel>,
    pub atlas: Arc<LabelAtlas>,
    pub lights: Vec<Light>,
    /// The effects the scene enables: opacity expression, shading, colour modes.
    pub effects: EffectPlan,
    pub background: [f64; 4],
    /// blake3 (hex) of the resolved spec, the model's bytes and the renderer version.
    pub content_hash: String,
}

impl Scene {
    /// Loads the model through `models` and resolves every default.
    pub fn resolve(spec: SceneSpec, models: &ModelRoot) -> Result<Scene> {
        spec.validate()?;
        let model = models.load(&spec.model)?;
        Scene::with_model(spec, model)
    }

    /// Resolves a spec against an already loaded model.
    pub fn with_model(spec: SceneSpec, model: Arc<Model>) -> Result<Scene> {
        spec.validate()?;
        // The resolved spec names every value used, defaults included (manifests record
        // it; the content hash covers it, so an explicit default hashes like an omitted one).
        let mut spec = spec;
        let camera = &mut spec.camera;
        if camera.projection == Projection::Perspective && camera.fov_y_deg.is_none() {
            camera.fov_y_deg = Some(DEFAULT_FOV_Y_DEG);
        }
        let (near, far) = camera.clip_planes();
        camera.near = Some(near);
        camera.far = Some(far);
        let effects = EffectPlan::resolve(&spec);
        spec.opacity = Some(effects.opacity.clone());
        spec.shading = Some(effects.shading.clone());
        if spec.layers.max.is_none() {
            spec.layers.max = Some(spec.method.map_or(16, |m| m.max_layers(spec.labels.len())));
        }
        // Written only where it is on, so that a scene without it hashes as before.
        if spec.labels_on_top.is_none() && spec.method.is_some_and(Method::labels_on_top) {
            spec.labels_on_top = Some(true);
        }
        let needed = effects.lights_needed();
        match &spec.lights {
            None => {
                spec.lights = Some(if needed == 3 {
                    three_point_lights()
                } else {
                    default_lights()
                });
            }
            Some(l) if l.len() < needed => {
                return Err(RenderError::spec(
                    "lights",
                    format!(
                        "{} shading and the three_point cue need three lights (key, fill, rim), got {}; \
                         leave `lights` out for the default rig",
                        effects.shading.name(),
                        l.len()
                    ),
                ));
            }
            Some(_) => {}
        }
        if model.meshes.len() + spec.labels.len() > MAX_MESHES {
            return Err(RenderError::Limit(format!(
                "{} has {} meshes; at most {MAX_MESHES}",
                model.source,
                model.meshes.len()
            )));
        }
        for name in spec.meshes.keys() {
            if model.mesh_index(name).is_none() {
                let names: Vec<&str> = model.meshes.iter().map(|m| m.name.as_str()).collect();
                return Err(RenderError::spec(
                    format!("meshes.{name}"),
                    format!(
                        "{} has no mesh named {name:?} (it has: {})",
                        spec.model,
                        names.join(", ")
                    ),
                ));
            }
        }
        let materials: Vec<Material> = model
            .meshes
            .iter()
            .enumerate()
            .map(|(i, mesh)| {
                let o = spec.meshes.get(&mesh.name).cloned().unwrap_or_default();
                let colour = o
                    .colour
                    .or(spec.material.colour)
                    .map(|c| c.0)
                    .unwrap_or(PALETTE[i % PALETTE.len()]);
                Material {
                    colour,
                    opacity: o.opacity.unwrap_or(spec.material.opacity),
                    fixed_opacity: o.opacity.is_some(),
                    label: false,
                    importance: o.importance.unwrap_or(spec.material.importance),
                    visible: o.visible.unwrap_or(true),
                }
            })
            .collect();
        let lights = spec
            .lights
            .iter()
            .flatten()
            .map(|l| {
                let d = DVec3::from(l.direction).normalize();
                let c = l.colour.0;
                Light {
                    direction: d.into(),
                    radiance: [c[0] * l.intensity, c[1] * l.intensity, c[2] * l.intensity],
                }
            })
            .collect();
        let (centre, radius) = model.bounding_sphere();
        let camera = Camera::fit(&spec.camera, spec.size, centre, radius);
        let mut materials: Vec<Material> = materials;
        let (labels, atlas) = layout(&spec.labels, &camera, model.meshes.len() as u32)?;
        materials.extend(labels.iter().map(|l| Material {
            colour: l.colour,
            opacity: l.opacity,
            fixed_opacity: true,
            label: true,
            importance: 0.0,
            visible: true,
        }));
        let content_hash = {
            let mut h = blake3::Hasher::new();
            h.update(crate::VERSION.as_bytes());
            h.update(b"\0");
            h.update(model.content_hash.as_bytes());
            h.update(b"\0");
            h.update(
                serde_json::to_string(&spec)
                    .expect("a spec always serialises")
                    .as_bytes(),
            );
            h.finalize().to_hex().to_string()
        };
        Ok(Scene {
            effects,
            labels,
            atlas: Arc::new(atlas),
            background: spec.background.0,
            spec,
            model,
            camera,
            materials,
            lights,
            content_hash,
        })
    }

    pub fn width(&self) -> u32 {
        self.camera.width
    }

    pub fn height(&self) -> u32 {
        self.camera.height
    }

    pub fn layer_budget(&self) -> u32 {
        self.spec.layers.max.unwrap_or(16)
    }

    /// Whether labels are drawn without a depth test: both renderers then put every label
    /// sample at normalised depth 0, in front of every surface.
    pub fn labels_on_top(&self) -> bool {
        self.spec.labels_on_top == Some(true)
    }

    /// Whether mesh id `mesh` (0-based, as in `materials`) is a label.
    pub fn is_label(&self, mesh: u32) -> bool {
        mesh as usize >= self.model.meshes.len()
    }

    /// Meshes that are drawn, with their index.
    pub fn visible_meshes(&self) -> impl Iterator<Item = (usize, &crate::geometry::Mesh)> {
        self.model
            .meshes
            .iter()
            .enumerate()
            .filter(|(i, _)| self.materials[*i].visible)
    }
}

/// Where relative model paths of scene specs are resolved, with a cache of loaded
/// models keyed by path, size and modification time.
pub struct ModelRoot {
    root: PathBuf,
    cache: Mutex<HashMap<PathBuf, (u64, Option<std::time::SystemTime>, Arc<Model>)>>,
}

impl ModelRoot {
    pub fn new(root: impl Into<PathBuf>) -> ModelRoot {
        ModelRoot {
            root: root.into(),
            cache: Mutex::new(HashMap::new()),
        }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Joins a spec's model path to the root. Absolute paths and `..` are refused, so a
    /// scene spec can never reach outside the root.
    pub fn resolve_path(&self, model: &str) -> Result<PathBuf> {
        let rel = Path::new(model);
        let mut clean = PathBuf::new();
        for c in rel.components() {
            match c {
                Component::Normal(part) => clean.push(part),
                Component::CurDir => {}
                _ => {
                    return Err(RenderError::spec(
                        "model",
                        format!(
                            "{model:?} must be a relative path inside the model root ({}) without `..`",
                            self.root.display()
                        ),
                    ));
                }
            }
        }
        if clean.as_os_str().is_empty() {
            return Err(RenderError::spec("model", "must name an OBJ file"));
        }
        Ok(self.root.join(clean))
    }

    pub fn load(&self, model: &str) -> Result<Arc<Model>> {
        let path = self.resolve_path(model)?;
        let meta = std::fs::metadata(&path).map_err(|e| RenderError::Model {
            file: path.clone(),
            line: None,
            message: format!("cannot read: {e}"),
        })?;
        let stamp = (meta.len(), meta.modified().ok());
        if let Some((len, modified, m)) = self.cache.lock().unwrap_or_else(PoisonError::into_inner).get(&path)
            && (*len, *modified) == stamp
        {
            return Ok(m.clone());
        }
        let mut loaded = load_obj(&path)?;
        loaded.source = model.to_string();
        let loaded = Arc::new(loaded);
        // Two threads that missed the cache together both load; the first to get back
        // keeps its copy and the other takes it, so that every caller of one file (as
        // it is) holds the same `Arc`. Geometry made for a view is keyed by that
        // pointer: a second copy made a concurrent verification refuse its own scenes
        // ("model geometry can only be reused for … the same model").
        let mut cache = self.cache.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some((len, modified, m)) = cache.get(&path)
            && (*len, *modified) == stamp
        {
            return Ok(m.clone());
        }
        cache.insert(path, (stamp.0, stamp.1, loaded.clone()));
        Ok(loaded)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn concurrent_loads_of_one_file_share_one_model() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("tri.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
        for _ in 0..20 {
            let root = Arc::new(ModelRoot::new(dir.path()));
            let barrier = Arc::new(std::sync::Barrier::new(8));
            let models: Vec<Arc<Model>> = (0..8)
                .map(|_| {
                    let (root, barrier) = (root.clone(), barrier.clone());
                    std::thread::spawn(move || {
                        barrier.wait();
                        root.load("tri.obj").unwrap()
                    })
                })
                .collect::<Vec<_>>()
                .into_iter()
                .map(|t| t.join().unwrap())
                .collect();
            let again = root.load("tri.obj").unwrap();
            assert!(
                models.iter().all(|m| Arc::ptr_eq(m, &again)),
                "one Arc for every caller"
            );
        }
    }

    #[test]
    fn model_paths_cannot_leave_the_root() {
        let root = ModelRoot::new("/srv/models");
        assert_eq!(
            root.resolve_path("models/bunny.obj").unwrap(),
            Path::new("/srv/models/models/bunny.obj")
        );
        assert_eq!(root.resolve_path("./a.obj").unwrap(), Path::new("/srv/models/a.obj"));
        for bad in ["../secret.obj", "a/../../b.obj", "/etc/passwd", "", "."] {
            let e = root.resolve_path(bad).unwrap_err().to_string();
            assert!(e.contains("model"), "{bad}: {e}");
        }
    }

    fn two_mesh_model() -> Arc<Model> {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\no shell\nf 1 2 3\no skull\nf 1 3 2\n";
        Arc::new(crate::geometry::load_obj_bytes(text.as_bytes(), Path::new("m.obj")).unwrap())
    }

    #[test]
    fn overrides_apply_by_name_and_unknown_names_list_the_real_ones() {
        let spec = SceneSpec::from_json(
            r#"{"model": "m.obj", "material": {"opacity": 0.3},
                "meshes": {"skull": {"colour": [1, 0, 0], "opacity": 1, "visible": false}}}"#,
        )
        .unwrap();
        let scene = Scene::with_model(spec, two_mesh_model()).unwrap();
        assert_eq!(scene.materials[0].opacity, 0.3);
        assert_eq!(scene.materials[0].colour, PALETTE[0]);
        assert_eq!(scene.materials[1].colour, [1.0, 0.0, 0.0]);
        assert!(!scene.materials[1].visible);
        assert_eq!(scene.visible_meshes().count(), 1);

        let spec = SceneSpec::from_json(r#"{"model": "m.obj", "meshes": {"brain": {"opacity": 1}}}"#).unwrap();
        let e = Scene::with_model(spec, two_mesh_model()).unwrap_err().to_string();
        assert!(e.contains("meshes.brain") && e.contains("shell, skull"), "{e}");
    }

    #[test]
    fn the_resolved_spec_records_every_default() {
        let spec = SceneSpec::from_json(r#"{"model": "m.obj", "camera": {"projection": "perspective"}}"#).unwrap();
        let scene = Scene::with_model(spec, two_mesh_model()).unwrap();
        let c = &scene.spec.camera;
        assert_eq!(c.fov_y_deg, Some(DEFAULT_FOV_Y_DEG));
        assert_eq!((c.near, c.far), (Some(scene.camera.near), Some(scene.camera.far)));
        // An explicit default is the same scene as an omitted one.
        let explicit = SceneSpec::from_json(&serde_json::to_string(&scene.spec).unwrap()).unwrap();
        assert_eq!(
            Scene::with_model(explicit, two_mesh_model()).unwrap().content_hash,
            scene.content_hash
        );
    }

    #[test]
    fn content_hash_changes_with_any_value_and_not_without() {
        let a = SceneSpec::from_json(r#"{"model": "m.obj"}"#).unwrap();
        let mut b = a.clone();
        b.camera.yaw_deg = 1.0;
        let h = |s: SceneSpec| Scene::with_model(s, two_mesh_model()).unwrap().content_hash;
        assert_eq!(h(a.clone()), h(a.clone()));
        assert_ne!(h(a), h(b));
    }
}
