//! Host-side twins of the shaders' uniform and storage structs, filled from a
//! [`Scene`]. Layouts follow WGSL's rules (vec4 alignment); each struct's comment names
//! the WGSL struct it must match byte for byte.

use bytemuck::{Pod, Zeroable};
use glam::DMat4;

use crate::effects::plan::MAX_SLOTS;
use crate::layers::DEPTH_MERGE_EPSILON;
use crate::reference::VANISHED_NORMAL_LEN2;
use crate::scene::Scene;
use crate::spec::{ColourSpec, MAX_LIGHTS, ShadingSpec};

fn mat(m: DMat4) -> [[f32; 4]; 4] {
    m.as_mat4().to_cols_array_2d()
}

fn vec4(v: [f64; 3], w: f32) -> [f32; 4] {
    [v[0] as f32, v[1] as f32, v[2] as f32, w]
}

/// `Frame` in peel.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct FrameUniform {
    model_view: [[f32; 4]; 4],
    normal_matrix: [[f32; 4]; 4],
    projection: [[f32; 4]; 4],
    near: f32,
    far: f32,
    eps: f32,
    vanished_normal_len2: f32,
    /// Meshes from this id on are labels (their fragments test the glyph atlas).
    first_label: u32,
    /// 1 when labels are drawn without a depth test (`Scene::labels_on_top`).
    labels_on_top: u32,
    atlas_size: [f32; 2],
}

impl FrameUniform {
    pub fn new(scene: &Scene) -> FrameUniform {
        let cam = &scene.camera;
        // Vertices (meshes' and labels') are uploaded relative to the model's origin,
        // which this f64 product folds in before the matrix is rounded to f32.
        let mv = cam.model_view() * scene.model.origin_matrix();
        FrameUniform {
            model_view: mat(mv),
            normal_matrix: mat(DMat4::from_mat3(cam.normal_matrix())),
            projection: mat(cam.projection_matrix),
            near: cam.near as f32,
            far: cam.far as f32,
            eps: DEPTH_MERGE_EPSILON,
            vanished_normal_len2: VANISHED_NORMAL_LEN2 as f32,
            first_label: scene.model.meshes.len() as u32,
            labels_on_top: u32::from(scene.labels_on_top()),
            atlas_size: [scene.atlas.width.max(1) as f32, scene.atlas.height.max(1) as f32],
        }
    }
}

/// `Light` in shade.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct LightUniform {
    direction: [f32; 4],
    radiance: [f32; 4],
}

/// `Params` in sample.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct ShadeUniform {
    width: u32,
    height: u32,
    /// Padding (`unused` in sample.wgsl): the light count and the projection reach the
    /// shaders as pipeline constants (`gpu::shader::SceneConstants`).
    unused: [u32; 2],
    near: f32,
    far: f32,
    half_extent: [f32; 2],
    shading: [f32; 4],
    edge: [f32; 4],
    edge_colour: [f32; 4],
    chroma_near: [f32; 4],
    chroma_far: [f32; 4],
    lights: [LightUniform; MAX_LIGHTS],
    slots: [[f32; 4]; MAX_SLOTS / 4],
}

impl ShadeUniform {
    pub fn new(scene: &Scene) -> ShadeUniform {
        let cam = &scene.camera;
        let plan = &scene.effects;
        let mut lights = [LightUniform::zeroed(); MAX_LIGHTS];
        for (slot, l) in lights.iter_mut().zip(&scene.lights) {
            slot.direction = vec4(l.direction, 0.0);
            slot.radiance = vec4(l.radiance, 0.0);
        }
        let f = |v: f64| v as f32;
        let shading = match plan.shading {
            ShadingSpec::Unlit {} => [0.0; 4],
            ShadingSpec::Lambert { ambient, diffuse } => [f(ambient), f(diffuse), 0.0, 1.0],
            ShadingSpec::Phong {
                ambient,
                diffuse,
                specular,
                shininess,
            } => [f(ambient), f(diffuse), f(specular), f(shininess)],
            ShadingSpec::Gooch {
                alpha,
                beta,
                blue,
                yellow,
            } => [f(alpha), f(beta), f(blue), f(yellow)],
            ShadingSpec::Npr {
                ambient,
                specular_power,
                ..
            } => [f(ambient), f(specular_power), 0.0, 0.0],
        };
        let (edge, edge_colour) = match &plan.edges {
            Some(e) => (
                [f(e.threshold), f(e.depth_gain), e.opaque as u8 as f32, 0.0],
                vec4(e.colour.0, 1.0),
            ),
            None => ([1.0, 0.0, 0.0, 0.0], [0.0; 4]),
        };
        let (chroma_near, chroma_far) = match &plan.colour {
            Some(ColourSpec::Chromadepth {
                near,
                far,
                distance_weight,
                curvature_weight,
            }) => (vec4(near.0, f(*distance_weight)), vec4(far.0, f(*curvature_weight))),
            _ => ([0.0; 4], [0.0; 4]),
        };
        let mut slots = [[0.0f32; 4]; MAX_SLOTS / 4];
        for (i, v) in plan.slots().into_iter().take(MAX_SLOTS).enumerate() {
            slots[i / 4][i % 4] = v;
        }
        ShadeUniform {
            width: scene.width(),
            height: scene.height(),
            unused: [0; 2],
            near: cam.near as f32,
            far: cam.far as f32,
            half_extent: [cam.half_extent[0] as f32, cam.half_extent[1] as f32],
            shading,
            edge,
            edge_colour,
            chroma_near,
            chroma_far,
            lights,
            slots,
        }
    }
}

/// `Composite` in background.wgsl (finish.wgsl's and onepass.wgsl's uniform).
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct FinishUniform {
    width: u32,
    height: u32,
    /// Layers the one-pass composite shades.
    budget: u32,
    pad: u32,
    background: [f32; 4],
}

impl FinishUniform {
    pub fn new(scene: &Scene) -> FinishUniform {
        FinishUniform {
            width: scene.width(),
            height: scene.height(),
            budget: scene.layer_budget(),
            pad: 0,
            background: scene.background.map(|v| v as f32),
        }
    }
}

/// `Material` in shade.wgsl: rgb + opacity, then importance, the fixed-opacity flag
/// and the label flag.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct MaterialUniform {
    colour: [f32; 4],
    extra: [f32; 4],
}

pub(crate) fn materials(scene: &Scene) -> Vec<MaterialUniform> {
    scene
        .materials
        .iter()
        .map(|m| MaterialUniform {
            colour: vec4(m.colour, m.opacity as f32),
            extra: [
                m.importance as f32,
                m.fixed_opacity as u8 as f32,
                m.label as u8 as f32,
                0.0,
            ],
        })
        .collect()
}

/// Vertex buffer layout of peel.wgsl's `vs_main`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
    /// Atlas coordinates (labels only; 0 on the model).
    pub uv: [f32; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_match_the_wgsl_structs() {
        // Sizes as WGSL lays the structs out (naga would reject a binding that is smaller).
        assert_eq!(std::mem::size_of::<FrameUniform>(), 3 * 64 + 32);
        assert_eq!(
            std::mem::size_of::<ShadeUniform>(),
            112 + MAX_LIGHTS * 32 + MAX_SLOTS * 4
        );
        assert_eq!(std::mem::size_of::<FinishUniform>(), 32);
        assert_eq!(std::mem::size_of::<MaterialUniform>(), 32);
        assert_eq!(std::mem::size_of::<Vertex>(), 32);
    }
}
