//! The orbit camera and its projection.

use super::*;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Projection {
    #[default]
    Orthographic,
    Perspective,
}

/// An orbit camera around the fitted model (the model is scaled into the unit sphere).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    #[serde(default)]
    pub projection: Projection,
    /// Rotation of the camera around the model's up axis (+Y); positive moves the
    /// camera towards +X, so the model's right side turns into view.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Elevation of the camera; positive looks down on the model.
    #[serde(default)]
    pub pitch_deg: f64,
    /// Rotation of the image around the viewing axis, counter-clockwise on screen.
    #[serde(default)]
    pub roll_deg: f64,
    /// Magnification; 1 fits the model's bounding sphere into the shorter image side.
    #[serde(default = "default_zoom")]
    pub zoom: f64,
    /// Vertical field of view of the perspective camera, before zoom (shorter image side).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fov_y_deg: Option<f64>,
    /// Near clipping distance from the camera, in fitted units (the model's bounding
    /// sphere has radius 1). Defaults to just in front of the sphere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub near: Option<f64>,
    /// Far clipping distance from the camera, in fitted units. Defaults to just behind
    /// the sphere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub far: Option<f64>,
}

pub(crate) fn default_zoom() -> f64 {
    1.0
}

pub const DEFAULT_FOV_Y_DEG: f64 = 30.0;

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            projection: Projection::Orthographic,
            yaw_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
            zoom: default_zoom(),
            fov_y_deg: None,
            near: None,
            far: None,
        }
    }
}
