//! One model seen from one view ([`ViewContext`]): its first-surface map, where anchors
//! are fair, and how deep a label may lie; and the views of a recipe.

use super::*;

/// One model seen from one view, ready for placing labels and gauges.
pub(crate) struct ViewContext {
    pub(crate) model: Arc<Model>,
    pub(crate) spec: SceneSpec,
    pub(crate) scene: Scene,
    pub(crate) map: SurfaceMap,
    /// The view's model geometry, shared by every candidate's rendered check.
    pub(crate) geometry: ModelGeometry,
    /// Pixels (index) where an anchor is fair: on the model, away from every edge.
    pub(crate) safe: Vec<usize>,
    /// Summed-area table of pixels on the model ((w + 1) × (h + 1)), so that whether a
    /// label's box lies wholly over the model costs four lookups.
    pub(crate) on_model: Vec<u32>,
}

impl ViewContext {
    pub(crate) fn new(model: Arc<Model>, spec: SceneSpec, fairness: &Fairness) -> Result<ViewContext> {
        let scene = Scene::with_model(spec.clone(), model.clone())?;
        let (map, geometry) = SurfaceMap::with_geometry(&scene);
        let safe = (0..map.width * map.height)
            .filter(|&i| is_fair_anchor(&map, i, fairness))
            .collect();
        let (w, h) = (map.width, map.height);
        let mut on_model = vec![0u32; (w + 1) * (h + 1)];
        for y in 0..h {
            for x in 0..w {
                let here = u32::from(map.first[y * w + x].is_some());
                on_model[(y + 1) * (w + 1) + x + 1] =
                    here + on_model[y * (w + 1) + x + 1] + on_model[(y + 1) * (w + 1) + x] - on_model[y * (w + 1) + x];
            }
        }
        Ok(ViewContext {
            model,
            spec,
            scene,
            map,
            geometry,
            safe,
            on_model,
        })
    }

    /// The pixel range `[x0, x1) × [y0, y1)` whose centres lie in the box of extent
    /// `(w, h)` centred on pixel `anchor`, clipped to the image.
    pub(crate) fn box_range(&self, anchor: usize, (w, h): (f64, f64)) -> (usize, usize, usize, usize) {
        let width = self.map.width;
        let (cx, cy) = ((anchor % width) as f64 + 0.5, (anchor / width) as f64 + 0.5);
        // Pixel x's centre x + 0.5 lies in [c − w/2, c + w/2].
        let first = |c: f64, half: f64| (c - half - 0.5).ceil().max(0.0) as usize;
        let last = |c: f64, half: f64, n: usize| ((c + half - 0.5).floor() + 1.0).clamp(0.0, n as f64) as usize;
        (
            first(cx, w / 2.0),
            first(cy, h / 2.0),
            last(cx, w / 2.0, width),
            last(cy, h / 2.0, self.map.height),
        )
    }

    /// Whether every pixel under a label's box is on the model.
    pub(crate) fn box_on_model(&self, anchor: usize, extent: (f64, f64)) -> bool {
        let (x0, y0, x1, y1) = self.box_range(anchor, extent);
        if x1 <= x0 || y1 <= y0 {
            return false;
        }
        let w1 = self.map.width + 1;
        let t = &self.on_model;
        let inside = t[y1 * w1 + x1] + t[y0 * w1 + x0] - t[y0 * w1 + x1] - t[y1 * w1 + x0];
        inside as usize == (x1 - x0) * (y1 - y0)
    }

    /// Why no scene of this view can be fair, if none can.
    pub(crate) fn unusable(&self, id: &str, least_safe: usize) -> Option<Rejection> {
        let reason = if self.map.touches_border() {
            "the model is cut off by the image border in this view (lower the recipe's zoom)".to_string()
        } else if self.safe.len() < least_safe {
            "the model has too few pixels far enough from its silhouette in this view".to_string()
        } else {
            return None;
        };
        Some(Rejection {
            scene: id.into(),
            reason,
        })
    }

    /// A label of `text` centred on pixel `i`, `offset` behind the visible surface
    /// there (negative: in front), `height_px` tall on screen.
    pub(crate) fn label_at(&self, text: &str, i: usize, offset: f64, height_px: f64) -> (LabelSpec, f64, f64) {
        let w = self.map.width;
        let (x, y) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let surface = self.map.first[i].expect("anchors are on the model").depth;
        let depth = surface + offset;
        let cam = &self.scene.camera;
        let to_model = cam.model_view().inverse();
        let position = to_model.transform_point3(cam.view_position(x, y, depth));
        let height = to_model
            .transform_vector3(DVec3::Y * height_px * self.map.pixel_size)
            .length();
        (
            LabelSpec {
                text: text.to_string(),
                position: position.into(),
                height,
                normal: None,
                up: None,
                colour: Rgb([0.0, 0.0, 0.0]),
                opacity: 1.0,
            },
            depth,
            surface,
        )
    }

    pub(crate) fn with_labels(&self, labels: Vec<LabelSpec>) -> Result<(SceneSpec, Scene)> {
        let mut spec = self.spec.clone();
        spec.labels = labels;
        let scene = Scene::with_model(spec.clone(), self.model.clone())?;
        Ok((spec, scene))
    }

    /// Width and height on screen of a label of `text` (orthographic and facing the
    /// camera, its box does not depend on where it is placed), measured on the first
    /// safe pixel.
    pub(crate) fn label_extent(&self, text: &str, height_px: f64) -> Result<(f64, f64)> {
        let (l, _, _) = self.label_at(text, self.safe[0], 0.0, height_px);
        let (_, scene) = self.with_labels(vec![l])?;
        let b = scene.labels[0].bbox.unwrap_or([0.0; 4]);
        Ok((b[2] - b[0], b[3] - b[1]))
    }

    /// Safe pixels on which a label of this extent lies wholly inside the image and
    /// wholly over the model (so that the opaque method can hide it, or cut it).
    pub(crate) fn anchors_for(&self, extent: (f64, f64)) -> Vec<usize> {
        let (w, h) = extent;
        let (iw, ih) = (self.map.width as f64, self.map.height as f64);
        let m = IMAGE_INSET_PX + 1.0;
        self.safe
            .iter()
            .copied()
            .filter(|&i| {
                let (x, y) = ((i % self.map.width) as f64 + 0.5, (i / self.map.width) as f64 + 0.5);
                x - w / 2.0 >= m && x + w / 2.0 <= iw - m && y - h / 2.0 >= m && y + h / 2.0 <= ih - m
            })
            .filter(|&i| self.box_on_model(i, extent))
            .collect()
    }

    /// The first surface under every pixel centre of a label's box (extent `(w, h)`,
    /// centred on pixel `anchor`), or None where part of the box is off the model.
    pub(crate) fn surface_under(&self, anchor: usize, extent: (f64, f64)) -> Option<Vec<FirstSurface>> {
        let (x0, y0, x1, y1) = self.box_range(anchor, extent);
        let mut under = Vec::with_capacity((x1 - x0) * (y1 - y0));
        for y in y0..y1 {
            for x in x0..x1 {
                under.push(*self.map.at(x, y)?);
            }
        }
        (!under.is_empty()).then_some(under)
    }

    /// How far from its surface (at its centre) a label of this extent, centred on
    /// `anchor` and crossing the surface ([`CROSSING_QUANTILES`]), can lie at most
    /// within the recipe's range; 0 where its box is not wholly over the model.
    pub(crate) fn relief(&self, anchor: usize, extent: (f64, f64), fairness: &Fairness) -> f64 {
        let Some(under) = self.surface_under(anchor, extent) else {
            return 0.0;
        };
        let mut depths: Vec<f64> = under.iter().map(|f| f.depth).collect();
        depths.sort_by(f64::total_cmp);
        let s = self.surface(anchor).depth;
        let lo = (quantile(&depths, CROSSING_QUANTILES.0) - s).max(-fairness.max_in_front);
        let hi = (quantile(&depths, CROSSING_QUANTILES.1) - s).min(fairness.max_behind);
        lo.abs().max(hi.abs())
    }

    pub(crate) fn surface(&self, i: usize) -> FirstSurface {
        self.map.first[i].expect("anchors are on the model")
    }
}

/// The method-less scene spec of a view.
pub fn view_spec(model: &str, size: [u32; 2], zoom: f64, v: &View) -> SceneSpec {
    SceneSpec {
        model: model.to_string(),
        size,
        camera: CameraSpec {
            projection: Projection::Orthographic,
            yaw_deg: v.yaw_deg,
            pitch_deg: v.pitch_deg,
            zoom,
            ..CameraSpec::default()
        },
        ..SceneSpec::from_json(&serde_json::json!({ "model": model }).to_string()).expect("a minimal spec is valid")
    }
}

/// The test views of a recipe: evenly spaced yaw starting 30° off the model's front
/// (an axis-aligned front view often shows a model at its flattest).
pub fn test_views(recipe: &Recipe) -> Vec<View> {
    (0..recipe.views)
        .map(|k| View {
            yaw_deg: 30.0 + 360.0 * k as f64 / recipe.views as f64,
            pitch_deg: recipe.pitch_deg,
        })
        .collect()
}

/// The practice view: halfway between the first two test views (or opposite the only
/// one), from a little higher, so it is never a test view.
pub fn practice_view(recipe: &Recipe) -> View {
    View {
        yaw_deg: 30.0 + 180.0 / recipe.views as f64,
        pitch_deg: (recipe.pitch_deg + 15.0).clamp(-89.0, 89.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn recipe(views: u32, pitch_deg: f64) -> Recipe {
        let mut r = Recipe::from_json(r#"{"models": ["models/bunny.obj"]}"#).unwrap();
        r.views = views;
        r.pitch_deg = pitch_deg;
        r
    }

    #[test]
    fn test_views_are_evenly_spaced_from_30_degrees_and_the_practice_view_is_none_of_them() {
        for n in [1u32, 2, 3, 8] {
            let r = recipe(n, 10.0);
            let views = test_views(&r);
            assert_eq!(views.len(), n as usize);
            assert_eq!(views[0].yaw_deg, 30.0);
            for w in views.windows(2) {
                assert!((w[1].yaw_deg - w[0].yaw_deg - 360.0 / n as f64).abs() < 1e-9);
            }
            let p = practice_view(&r);
            assert!(
                views
                    .iter()
                    .all(|v| v.yaw_deg != p.yaw_deg || v.pitch_deg != p.pitch_deg),
                "n = {n}"
            );
        }
        // A practice view from higher stays a view: pitch within ±89°.
        assert_eq!(practice_view(&recipe(2, 85.0)).pitch_deg, 89.0);
    }
}
