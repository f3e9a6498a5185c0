//! The camera: fitting the model into the view, the matrices the GPU uses, and the
//! rays the CPU reference casts through the same pixel centres.
//!
//! Conventions (wgpu's): view space is right-handed with the camera at the origin
//! looking down −Z, +Y up. NDC z is in [0, 1]. Pixel (0, 0) is the top-left pixel and
//! pixel centres lie at +0.5. "View depth" is the distance along the view direction,
//! `−z_view`, and "normalised depth" maps [near, far] linearly onto [0, 1].

use crate::spec::{CameraSpec, DEFAULT_FOV_Y_DEG, Projection};
use glam::dcamera::rh::proj::directx;
use glam::{DMat3, DMat4, DVec3, DVec4};

/// Camera distance of the orthographic camera from the model's centre (fitted units).
/// Any value beyond the bounding sphere gives the same image; 3 keeps near > 0.
pub const ORTHO_DISTANCE: f64 = 3.0;

/// Default clip planes sit 1 % outside the bounding sphere, so no geometry of the
/// fitted model is ever clipped and no fragment lands exactly on a clip plane.
const CLIP_MARGIN: f64 = 0.01;

impl CameraSpec {
    /// Distance from the camera to the fitted model's centre, and the half extent of
    /// the shorter image side before zoom (orthographic: view units; perspective: the
    /// tangent of the half angle). The perspective camera stands where the bounding
    /// sphere touches the frustum on the shorter side.
    pub fn distance_and_half_extent(&self) -> (f64, f64) {
        match self.projection {
            Projection::Orthographic => (ORTHO_DISTANCE, 1.0),
            Projection::Perspective => {
                let half = (self.fov_y_deg.unwrap_or(DEFAULT_FOV_Y_DEG) / 2.0).to_radians();
                (1.0 / half.sin(), half.tan())
            }
        }
    }

    /// The near and far clip distances, given or defaulted (just outside the sphere).
    pub fn clip_planes(&self) -> (f64, f64) {
        let (distance, _) = self.distance_and_half_extent();
        (
            self.near.unwrap_or((distance - 1.0) * (1.0 - CLIP_MARGIN)),
            self.far.unwrap_or((distance + 1.0) * (1.0 + CLIP_MARGIN)),
        )
    }
}

#[derive(Clone, Debug)]
pub struct Camera {
    pub projection: Projection,
    pub width: u32,
    pub height: u32,
    /// Model → fitted world: scale the bounding sphere to radius 1 at the origin.
    pub model: DMat4,
    pub view: DMat4,
    pub projection_matrix: DMat4,
    pub near: f64,
    pub far: f64,
    /// Orthographic: half the view's width and height in view units.
    /// Perspective: tangents of the half angles.
    pub half_extent: [f64; 2],
}

impl Camera {
    /// Fits a model with bounding sphere (`centre`, `radius`) into the view.
    pub fn fit(spec: &CameraSpec, size: [u32; 2], centre: [f64; 3], radius: f64) -> Camera {
        let [width, height] = size;
        // A model whose vertices all coincide has radius 0; scaling by 1/0 would make
        // every coordinate infinite. Its triangles are all degenerate anyway.
        let radius = if radius > 0.0 && radius.is_finite() {
            radius
        } else {
            1.0
        };
        let model = DMat4::from_scale(DVec3::splat(1.0 / radius)) * DMat4::from_translation(-DVec3::from(centre));

        let aspect = width as f64 / height as f64;
        let (distance, short) = spec.distance_and_half_extent();
        let short = short / spec.zoom;
        let half_extent = if aspect >= 1.0 {
            [short * aspect, short]
        } else {
            [short, short / aspect]
        };

        // Validation guarantees near < far (SceneSpec::validate checks clip_planes).
        let (near, far) = spec.clip_planes();

        let view = DMat4::from_rotation_z(spec.roll_deg.to_radians())
            * DMat4::from_translation(DVec3::new(0.0, 0.0, -distance))
            * DMat4::from_rotation_x(spec.pitch_deg.to_radians())
            * DMat4::from_rotation_y(-spec.yaw_deg.to_radians());

        let projection_matrix = match spec.projection {
            Projection::Orthographic => {
                let [hw, hh] = half_extent;
                // wgpu's NDC is Direct3D's: z in [0, 1], +Y up.
                directx::orthographic(-hw, hw, -hh, hh, near, far)
            }
            Projection::Perspective => {
                let fov_y = 2.0 * half_extent[1].atan();
                directx::perspective(fov_y, aspect, near, far)
            }
        };
        Camera {
            projection: spec.projection,
            width,
            height,
            model,
            view,
            projection_matrix,
            near,
            far,
            half_extent,
        }
    }

    pub fn model_view(&self) -> DMat4 {
        self.view * self.model
    }

    /// Model → view transform of normals. The fit is a uniform scale, whose inverse
    /// transpose only rescales normals, so the view's rotation alone is used: it keeps
    /// unit normals unit whatever the model's size (the scale would be 1/radius, and
    /// tiny or huge models would underflow or overflow the shader's f32 normals).
    pub fn normal_matrix(&self) -> DMat3 {
        DMat3::from_mat4(self.view).inverse().transpose()
    }

    /// NDC x and y of a continuous pixel coordinate (pixel centres at +0.5).
    pub fn ndc(&self, x: f64, y: f64) -> [f64; 2] {
        [2.0 * x / self.width as f64 - 1.0, 1.0 - 2.0 * y / self.height as f64]
    }

    /// The primary ray through continuous pixel coordinate (x, y), in view space.
    /// The direction has z = −1, so the ray parameter *is* the view depth.
    pub fn ray(&self, x: f64, y: f64) -> (DVec3, DVec3) {
        let [nx, ny] = self.ndc(x, y);
        let [ex, ey] = self.half_extent;
        match self.projection {
            Projection::Orthographic => (DVec3::new(nx * ex, ny * ey, 0.0), DVec3::new(0.0, 0.0, -1.0)),
            Projection::Perspective => (DVec3::ZERO, DVec3::new(nx * ex, ny * ey, -1.0)),
        }
    }

    /// The view-space point at view depth `depth` on the ray through (x, y).
    pub fn view_position(&self, x: f64, y: f64, depth: f64) -> DVec3 {
        let (o, d) = self.ray(x, y);
        o + d * depth
    }

    /// Unit vector from a view-space point towards the eye.
    pub fn to_eye(&self, view_pos: DVec3) -> DVec3 {
        match self.projection {
            Projection::Orthographic => DVec3::Z,
            Projection::Perspective => (-view_pos).try_normalize().unwrap_or(DVec3::Z),
        }
    }

    pub fn normalized_depth(&self, view_depth: f64) -> f64 {
        (view_depth - self.near) / (self.far - self.near)
    }

    pub fn view_depth(&self, normalized: f64) -> f64 {
        self.near + normalized * (self.far - self.near)
    }

    /// Projects a view-space point to continuous pixel coordinates and view depth.
    pub fn project_view(&self, p: DVec3) -> Option<[f64; 3]> {
        let clip = self.projection_matrix * DVec4::new(p.x, p.y, p.z, 1.0);
        if !(clip.w > 0.0) {
            return None;
        }
        let nx = clip.x / clip.w;
        let ny = clip.y / clip.w;
        Some([
            (nx + 1.0) * 0.5 * self.width as f64,
            (1.0 - ny) * 0.5 * self.height as f64,
            -p.z,
        ])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec(projection: Projection) -> CameraSpec {
        CameraSpec {
            projection,
            ..Default::default()
        }
    }

    #[test]
    fn rays_agree_with_the_projection_matrix() {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            let mut s = spec(projection);
            s.yaw_deg = 30.0;
            s.pitch_deg = 15.0;
            s.roll_deg = 10.0;
            s.zoom = 1.3;
            let cam = Camera::fit(&s, [320, 200], [1.0, 2.0, 3.0], 5.0);
            for (x, y, depth) in [
                (0.5, 0.5, cam.near + 0.1),
                (160.0, 100.0, 3.0),
                (319.5, 10.25, cam.far - 0.1),
            ] {
                let p = cam.view_position(x, y, depth);
                let [px, py, d] = cam.project_view(p).unwrap();
                assert!(
                    (px - x).abs() < 1e-9 && (py - y).abs() < 1e-9 && (d - depth).abs() < 1e-12,
                    "{projection:?}"
                );
                // And NDC z is in [0, 1] between near and far (wgpu convention).
                let clip = cam.projection_matrix * DVec4::new(p.x, p.y, p.z, 1.0);
                let z = clip.z / clip.w;
                assert!((0.0..=1.0).contains(&z));
            }
        }
    }

    #[test]
    fn the_fitted_sphere_lies_inside_the_clip_planes_and_the_view() {
        for projection in [Projection::Orthographic, Projection::Perspective] {
            let cam = Camera::fit(&spec(projection), [100, 100], [0.0; 3], 2.0);
            let centre = cam.model_view().transform_point3(DVec3::ZERO);
            let depth = -centre.z;
            assert!(cam.near < depth - 1.0 && depth + 1.0 < cam.far);
            // The model point at the top of the sphere (model y = +2) projects inside.
            let top = cam.model_view().transform_point3(DVec3::new(0.0, 2.0, 0.0));
            let [_, py, _] = cam.project_view(top).unwrap();
            assert!((0.0..=100.0).contains(&py), "{py}");
        }
    }

    #[test]
    fn yaw_turns_the_right_side_into_view_and_pitch_looks_down() {
        let mut s = spec(Projection::Orthographic);
        s.yaw_deg = 90.0;
        let cam = Camera::fit(&s, [10, 10], [0.0; 3], 1.0);
        // With the camera at +X, the model's +X point is closest to the eye.
        let p = cam.model_view().transform_point3(DVec3::X);
        assert!((p.z - (-2.0)).abs() < 1e-9, "{p}");
        s.yaw_deg = 0.0;
        s.pitch_deg = 90.0;
        let cam = Camera::fit(&s, [10, 10], [0.0; 3], 1.0);
        let p = cam.model_view().transform_point3(DVec3::Y);
        assert!((p.z - (-2.0)).abs() < 1e-9, "camera above: +Y nearest, {p}");
    }

    #[test]
    fn the_normal_matrix_is_a_rotation_for_models_of_any_size() {
        for radius in [1e-20, 1.0, 1e25] {
            let mut s = spec(Projection::Orthographic);
            s.yaw_deg = 40.0;
            let cam = Camera::fit(&s, [8, 8], [0.0; 3], radius);
            let n = cam.normal_matrix() * DVec3::new(0.0, 0.0, 1.0);
            assert!((n.length() - 1.0).abs() < 1e-12, "{radius}: {n}");
        }
    }

    #[test]
    fn degenerate_radius_does_not_produce_infinities() {
        let cam = Camera::fit(&spec(Projection::Orthographic), [8, 8], [1.0, 1.0, 1.0], 0.0);
        assert!(cam.model.to_cols_array().iter().all(|v| v.is_finite()));
    }

    #[test]
    fn wide_images_fit_the_sphere_in_their_height() {
        let cam = Camera::fit(&spec(Projection::Orthographic), [200, 100], [0.0; 3], 1.0);
        assert_eq!(cam.half_extent, [2.0, 1.0]);
        let cam = Camera::fit(&spec(Projection::Orthographic), [100, 200], [0.0; 3], 1.0);
        assert_eq!(cam.half_extent, [1.0, 2.0]);
    }
}
