//! Host-side twins of the shaders' uniform and storage structs, filled from a
//! [`Scene`]. Layouts follow WGSL's rules (vec4 alignment); each struct's comment names
//! the WGSL struct it must match byte for byte.

use bytemuck::{Pod, Zeroable};
use glam::DMat4;

use crate::layers::DEPTH_MERGE_EPSILON;
use crate::reference::VANISHED_NORMAL_LEN2;
use crate::scene::Scene;
use crate::spec::{MAX_LIGHTS, Projection};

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
}

impl FrameUniform {
    pub fn new(scene: &Scene) -> FrameUniform {
        let cam = &scene.camera;
        let mv = cam.model_view();
        FrameUniform {
            model_view: mat(mv),
            normal_matrix: mat(DMat4::from_mat3(cam.normal_matrix())),
            projection: mat(cam.projection_matrix),
            near: cam.near as f32,
            far: cam.far as f32,
            eps: DEPTH_MERGE_EPSILON,
            vanished_normal_len2: VANISHED_NORMAL_LEN2 as f32,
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

/// `Params` in shade.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct ShadeUniform {
    width: u32,
    height: u32,
    light_count: u32,
    perspective: u32,
    ambient: f32,
    diffuse: f32,
    specular: f32,
    shininess: f32,
    near: f32,
    far: f32,
    half_extent: [f32; 2],
    lights: [LightUniform; MAX_LIGHTS],
}

impl ShadeUniform {
    pub fn new(scene: &Scene) -> ShadeUniform {
        let cam = &scene.camera;
        let s = &scene.shading;
        let mut lights = [LightUniform::zeroed(); MAX_LIGHTS];
        for (slot, l) in lights.iter_mut().zip(&scene.lights) {
            slot.direction = vec4(l.direction, 0.0);
            slot.radiance = vec4(l.radiance, 0.0);
        }
        ShadeUniform {
            width: scene.width(),
            height: scene.height(),
            light_count: scene.lights.len() as u32,
            perspective: (cam.projection == Projection::Perspective) as u32,
            ambient: s.ambient as f32,
            diffuse: s.diffuse as f32,
            specular: s.specular as f32,
            shininess: s.shininess as f32,
            near: cam.near as f32,
            far: cam.far as f32,
            half_extent: [cam.half_extent[0] as f32, cam.half_extent[1] as f32],
            lights,
        }
    }
}

/// `Params` in finish.wgsl.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct FinishUniform {
    width: u32,
    height: u32,
    pad: [u32; 2],
    background: [f32; 4],
}

impl FinishUniform {
    pub fn new(scene: &Scene) -> FinishUniform {
        FinishUniform {
            width: scene.width(),
            height: scene.height(),
            pad: [0; 2],
            background: scene.background.map(|v| v as f32),
        }
    }
}

/// `Material` in shade.wgsl: rgb + opacity, then importance.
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
            extra: [m.importance as f32, 0.0, 0.0, 0.0],
        })
        .collect()
}

/// Vertex buffer layout of peel.wgsl's `vs_main`.
#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
pub(crate) struct Vertex {
    pub position: [f32; 3],
    pub normal: [f32; 3],
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_match_the_wgsl_structs() {
        // Sizes as WGSL lays the structs out (naga would reject a binding that is smaller).
        assert_eq!(std::mem::size_of::<FrameUniform>(), 3 * 64 + 16);
        assert_eq!(std::mem::size_of::<ShadeUniform>(), 48 + MAX_LIGHTS * 32);
        assert_eq!(std::mem::size_of::<FinishUniform>(), 32);
        assert_eq!(std::mem::size_of::<MaterialUniform>(), 32);
        assert_eq!(std::mem::size_of::<Vertex>(), 24);
    }
}
