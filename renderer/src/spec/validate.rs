//! [`SceneSpec::validate`]: every range the type system does not check, with the dotted
//! path of the field in the message.

use super::*;

impl SceneSpec {
    /// Checks every value that the type system does not. Mesh names are checked later,
    /// against the model, by [`crate::scene::Scene::resolve`].
    pub fn validate(&self) -> Result<()> {
        if self.model.trim().is_empty() {
            return Err(RenderError::spec("model", "must name an OBJ file"));
        }
        let [w, h] = self.size;
        if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
            return Err(RenderError::spec(
                "size",
                format!("each side must be in 1..={MAX_SIDE}, got [{w}, {h}]"),
            ));
        }
        if (w as u64) * (h as u64) > MAX_PIXELS {
            return Err(RenderError::spec(
                "size",
                format!("at most {MAX_PIXELS} pixels (4096²), got {}", w as u64 * h as u64),
            ));
        }
        let c = &self.camera;
        for (name, v) in [
            ("yaw_deg", c.yaw_deg),
            ("pitch_deg", c.pitch_deg),
            ("roll_deg", c.roll_deg),
        ] {
            finite(&format!("camera.{name}"), v)?;
        }
        finite("camera.zoom", c.zoom)?;
        if !(c.zoom >= 1e-3 && c.zoom <= 1000.0) {
            return Err(RenderError::spec(
                "camera.zoom",
                format!("must be in [0.001, 1000], got {}", c.zoom),
            ));
        }
        if let Some(fov) = c.fov_y_deg {
            if c.projection != Projection::Perspective {
                return Err(RenderError::spec(
                    "camera.fov_y_deg",
                    "only applies to \"projection\": \"perspective\"",
                ));
            }
            if !(fov > 0.5 && fov < 170.0) {
                return Err(RenderError::spec(
                    "camera.fov_y_deg",
                    format!("must be in (0.5, 170), got {fov}"),
                ));
            }
        }
        for (name, v) in [("near", c.near), ("far", c.far)] {
            if let Some(v) = v
                && !(v.is_finite() && v > 0.0 && v <= MAX_CLIP_DISTANCE)
            {
                return Err(RenderError::spec(
                    format!("camera.{name}"),
                    format!("must be a distance in (0, {MAX_CLIP_DISTANCE}], got {v}"),
                ));
            }
        }
        // Whichever plane is given must leave room for the other, defaulted or not;
        // nothing is moved silently.
        let (near, far) = c.clip_planes();
        if !(far - near >= 1e-6 * far) {
            let (field, msg) = match (c.near, c.far) {
                (Some(_), None) => (
                    "camera.near",
                    format!("({near}) must be nearer than the default far plane ({far}); set camera.far"),
                ),
                (None, Some(_)) => (
                    "camera.far",
                    format!("({far}) must be farther than the default near plane ({near}); set camera.near"),
                ),
                _ => (
                    "camera.far",
                    format!("must be greater than camera.near ({near}) by a millionth, got {far}"),
                ),
            };
            return Err(RenderError::spec(field, msg));
        }
        if let Some(max) = self.layers.max
            && (max == 0 || max > MAX_LAYERS)
        {
            return Err(RenderError::spec(
                "layers.max",
                format!("must be in 1..={MAX_LAYERS}, got {max}"),
            ));
        }
        unit("material.opacity", self.material.opacity)?;
        unit("material.importance", self.material.importance)?;
        for (name, o) in &self.meshes {
            if let Some(v) = o.opacity {
                unit(&format!("meshes.{name}.opacity"), v)?;
            }
            if let Some(v) = o.importance {
                unit(&format!("meshes.{name}.importance"), v)?;
            }
        }
        let lights = self.lights.as_deref().unwrap_or_default();
        if lights.len() > MAX_LIGHTS {
            return Err(RenderError::spec(
                "lights",
                format!("at most {MAX_LIGHTS} lights, got {}", lights.len()),
            ));
        }
        for (i, l) in lights.iter().enumerate() {
            let path = format!("lights[{i}].direction");
            for v in l.direction {
                finite(&path, v)?;
            }
            let len2: f64 = l.direction.iter().map(|v| v * v).sum();
            if !(len2 > 1e-18) || !len2.is_finite() {
                return Err(RenderError::spec(path, "must be a non-zero finite vector"));
            }
            finite(&format!("lights[{i}].intensity"), l.intensity)?;
            if !(0.0..=100.0).contains(&l.intensity) {
                return Err(RenderError::spec(
                    format!("lights[{i}].intensity"),
                    format!("must be in [0, 100], got {}", l.intensity),
                ));
            }
        }
        if let Some(shading) = &self.shading {
            shading.validate()?;
        }
        if let Some(e) = &self.edges {
            unit("edges.threshold", e.threshold)?;
            finite("edges.depth_gain", e.depth_gain)?;
            if !(0.0..=1000.0).contains(&e.depth_gain) {
                return Err(RenderError::spec(
                    "edges.depth_gain",
                    format!("must be in [0, 1000], got {}", e.depth_gain),
                ));
            }
        }
        if let Some(ColourSpec::Chromadepth {
            distance_weight,
            curvature_weight,
            ..
        }) = &self.colour
        {
            unit("colour.distance_weight", *distance_weight)?;
            unit("colour.curvature_weight", *curvature_weight)?;
        }
        if self.labels.len() > MAX_LABELS {
            return Err(RenderError::spec(
                "labels",
                format!("at most {MAX_LABELS} labels, got {}", self.labels.len()),
            ));
        }
        for (i, l) in self.labels.iter().enumerate() {
            let path = |f: &str| format!("labels[{i}].{f}");
            let chars = l.text.chars().count();
            if chars == 0 || chars > MAX_LABEL_CHARS || l.text.chars().any(char::is_control) {
                return Err(RenderError::spec(
                    path("text"),
                    format!("must be 1 to {MAX_LABEL_CHARS} printable characters, got {chars}"),
                ));
            }
            for v in l.position {
                finite(&path("position"), v)?;
            }
            finite(&path("height"), l.height)?;
            if !(l.height > 0.0) {
                return Err(RenderError::spec(
                    path("height"),
                    format!("must be positive, got {}", l.height),
                ));
            }
            for (field, v) in [("normal", l.normal), ("up", l.up)] {
                if let Some(v) = v {
                    let len2: f64 = v.iter().map(|c| c * c).sum();
                    if !(len2.is_finite() && len2 > 1e-18) {
                        return Err(RenderError::spec(path(field), "must be a non-zero finite vector"));
                    }
                }
            }
            unit(&path("opacity"), l.opacity)?;
        }
        Ok(())
    }
}

/// An exponent of a highlight: at least 1, so that `pow(x, e)` is continuous at
/// `x = 0` (and `pow(0, 0)`, undefined in WGSL, never arises).
pub(crate) fn exponent(path: &str, v: f64) -> Result<()> {
    finite(path, v)?;
    if (1.0..=4096.0).contains(&v) {
        Ok(())
    } else {
        Err(RenderError::spec(path, format!("must be in [1, 4096], got {v}")))
    }
}

pub(crate) fn finite(path: &str, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(RenderError::spec(path, format!("must be a finite number, got {v}")))
    }
}

pub(crate) fn unit(path: &str, v: f64) -> Result<()> {
    finite(path, v)?;
    if (0.0..=1.0).contains(&v) {
        Ok(())
    } else {
        Err(RenderError::spec(path, format!("must be in [0, 1], got {v}")))
    }
}
