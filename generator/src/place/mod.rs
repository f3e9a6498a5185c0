//! Placing a scene's labels and gauges: what every placement shares (the tally of
//! reasons, the scene's id, the final [`accept`]), with one module per kind of scene.

use super::*;

pub(crate) mod attention;
pub(crate) mod depth;
pub(crate) mod shape;

pub use attention::*;
pub(crate) use depth::*;
pub(crate) use shape::*;

/// Tallies the reasons of failed attempts, for the report of an unfair scene.
/// For a failed full check, the last attempt's detail is kept too: which label, in
/// which method, looked how (what a researcher needs to see why a method of their own
/// cannot meet its demand).
#[derive(Default)]
pub(crate) struct Reasons(BTreeMap<String, u32>, BTreeMap<String, String>);

impl Reasons {
    pub(crate) fn add(&mut self, why: impl Into<String>) {
        *self.0.entry(why.into()).or_default() += 1;
    }
    pub(crate) fn add_problem(&mut self, p: Problem) {
        if p.detail != p.kind {
            self.1.insert(p.kind.clone(), p.detail);
        }
        self.add(p.kind);
    }
    /// The scene `id` could not be placed: why, from the tally.
    pub(crate) fn rejection(&self, id: &str, attempts: u32, checked: u32) -> Rejection {
        Rejection {
            scene: id.into(),
            reason: self.summary(attempts, checked),
        }
    }
    pub(crate) fn summary(&self, attempts: u32, checked: u32) -> String {
        let mut v: Vec<(&String, &u32)> = self.0.iter().collect();
        v.sort_by(|a, b| b.1.cmp(a.1).then(a.0.cmp(b.0)));
        let parts: Vec<String> = v
            .iter()
            .map(|(w, n)| match self.1.get(*w) {
                Some(detail) if w.starts_with("in ") => format!("{n}× {w}, the last: {detail}"),
                _ => format!("{n}× {w}"),
            })
            .collect();
        format!(
            "no fair placement in {attempts} attempts, {checked} of them checked in full with their stimuli ({})",
            parts.join("; ")
        )
    }
}

/// Most candidate placements of one scene that get the full check, the one that renders
/// how their labels look in every method. Each costs a few label-sized windows of the
/// exact renderer per method (the model's BVH is built once per view); the geometric
/// filters before it are cheap and bounded by `fairness.attempts`.
pub const MAX_CHECKED_CANDIDATES: u32 = 48;

/// Anchors per label of a depth scene whose relief ([`ViewContext::relief`]) is measured
/// to find where a label can be the farther one of its pair.
pub(crate) const RELIEF_SAMPLES: usize = 2048;

/// A depth label is placed at a depth among those of the visible surface under its box,
/// at a quantile drawn from this range: it lies in front of the surface over roughly
/// that share of its box, which is what the opaque method will show of it (the rendered
/// check then measures the share exactly against [`visibility::CROSSING_MIN_SEEN`] and
/// [`visibility::CROSSING_MAX_SEEN`]).
pub const CROSSING_QUANTILES: (f64, f64) = (0.15, 0.85);

/// A text label is placed behind the deepest point of the visible surface under its box
/// by this many times `min_label_offset` (drawn), and in front of the second surface
/// everywhere: clear of the first surface (the two never merge into one sample, and the
/// opaque method hides the whole word), and seen through one layer only when the object
/// is transparent.
pub const TEXT_LABEL_BEHIND: (f64, f64) = (1.5, 3.0);

/// Offsets from the surface at each label's centre (behind: positive), one from each
/// of `ranges` (those that keep the label crossing its surface), that are at least
/// `min_label_offset` from 0 (label and surface never merge into one sample) and whose
/// absolute values differ by at least `depth_margin`; None where no such pair exists.
/// The label that can be farther from its surface is made the farther one, then both
/// offsets are drawn within what that leaves.
pub(crate) fn crossing_offsets(ranges: [(f64, f64); 2], fairness: &Fairness, rng: &mut Stream) -> Option<[f64; 2]> {
    let m = fairness.min_label_offset;
    // The largest and the smallest allowed |offset| of a range.
    let farthest = |(lo, hi): (f64, f64)| lo.abs().max(hi.abs());
    let nearest = |(lo, hi): (f64, f64)| if lo <= m && hi >= -m { m } else { lo.abs().min(hi.abs()) };
    if ranges.iter().any(|&(lo, hi)| !(lo <= hi) || farthest((lo, hi)) < m) {
        return None;
    }
    let far = if farthest(ranges[0]) >= farthest(ranges[1]) {
        0
    } else {
        1
    };
    let near = 1 - far;
    if farthest(ranges[far]) < nearest(ranges[near]) + fairness.depth_margin {
        return None;
    }
    for _ in 0..64 {
        let o = ranges.map(|(lo, hi)| rng.range(lo, hi));
        if o.iter().all(|v| v.abs() >= m) && o[far].abs() - o[near].abs() >= fairness.depth_margin {
            return Some(o);
        }
    }
    None
}

/// The deepest a label can lie over these pixels while no pixel sees it through more
/// than one layer: wherever it is behind the first surface it must be `margin` in front
/// of the second. A pixel limits the depth to its second surface (less the margin), or to
/// its first where the two are closer than the margin.
pub(crate) fn one_layer_limit(under: &[FirstSurface], margin: f64) -> f64 {
    under
        .iter()
        .map(|f| f.depth.max(f.second_depth - margin))
        .fold(f64::INFINITY, f64::min)
}

/// The value at quantile `q` in [0, 1] of sorted `v` (nearest rank).
pub(crate) fn quantile(sorted: &[f64], q: f64) -> f64 {
    let i = (q.clamp(0.0, 1.0) * (sorted.len() - 1) as f64).round() as usize;
    sorted[i]
}

/// Screen box checks shared by every label: inside the image, legible.
pub(crate) fn label_problem(placed: &PlacedLabel, size: [u32; 2], fairness: &Fairness) -> Option<&'static str> {
    let Some(b) = placed.bbox else {
        return Some("a label has no screen box");
    };
    let (w, h) = (size[0] as f64, size[1] as f64);
    if b[0] < IMAGE_INSET_PX || b[1] < IMAGE_INSET_PX || b[2] > w - IMAGE_INSET_PX || b[3] > h - IMAGE_INSET_PX {
        return Some("a label reaches out of the image");
    }
    if !(placed.screen_height_px >= fairness.min_label_px) {
        return Some("a label is too small to read");
    }
    None
}

pub(crate) fn label_truth(
    placed: &PlacedLabel,
    anchor: usize,
    width: usize,
    depth: f64,
    surface: f64,
    side: Option<Side>,
) -> LabelTruth {
    LabelTruth {
        text: placed.text.clone(),
        side,
        anchor: Pixel {
            x: (anchor % width) as u32,
            y: (anchor / width) as u32,
        },
        bbox: placed.bbox.expect("checked by label_problem"),
        screen_height_px: placed.screen_height_px,
        depth,
        surface_depth: surface,
        surface_distance: (depth - surface).abs(),
        looks: BTreeMap::new(),
    }
}

/// Which scene is being made: its id (which also keys its random stream), its model's
/// name in the package, its view, the recipe's seed and its methods.
pub(crate) struct SceneId<'a> {
    pub(crate) id: &'a str,
    pub(crate) model_name: &'a str,
    pub(crate) view: &'a View,
    pub(crate) seed: u64,
    pub(crate) methods: &'a [StudyMethod],
    /// The study's language: the attention checks' instructions are in it.
    pub(crate) language: Language,
}

impl<'a> SceneId<'a> {
    /// Scene `id` of the model named `model_name` seen from `view`, in the study that
    /// `recipe` and `methods` describe.
    pub(crate) fn new(
        id: &'a str,
        model_name: &'a str,
        view: &'a View,
        recipe: &'a Recipe,
        methods: &'a [StudyMethod],
    ) -> SceneId<'a> {
        SceneId {
            id,
            model_name,
            view,
            seed: recipe.seed,
            methods,
            language: recipe.language,
        }
    }
}

pub(crate) fn base_scene(at: &SceneId<'_>, task: Task, spec: SceneSpec) -> PackageScene {
    PackageScene {
        id: at.id.to_string(),
        task,
        practice: false,
        model_name: at.model_name.to_string(),
        view: at.view.clone(),
        spec,
        methods: BTreeMap::new(),
        normal_map: None,
        gauge_position: Vec::new(),
        left_text: None,
        right_text: None,
        closer: None,
        truth: Truth::default(),
        attention_check: false,
        instruction: None,
        after_trials: None,
    }
}

/// The last step of every placement: the candidate scene passes the very check that
/// `study import` runs ([`check_scene`]: its geometry, and its labels as each method's
/// stimulus shows them), and keeps what the stimuli showed; or the attempt fails with
/// the check's reason.
pub(crate) fn accept(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
    mut s: PackageScene,
) -> std::result::Result<PackageScene, Problem> {
    let against = Against {
        model: &view.model,
        methods: at.methods,
        fairness,
        map: &view.map,
        geometry: &view.geometry,
    };
    let looks = check_scene(&s, &against)?;
    for t in &mut s.truth.labels {
        t.looks = looks.get(&t.text).cloned().unwrap_or_default();
    }
    Ok(s)
}

/// [`accept`] of the `checked`-th candidate that got the full check: the scene, or
/// `None` with the refusal tallied in `reasons`.
pub(crate) fn accept_or_tally(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
    s: PackageScene,
    checked: u32,
    reasons: &mut Reasons,
) -> Option<PackageScene> {
    match accept(view, at, fairness, s) {
        Ok(s) => Some(s),
        Err(p) => {
            tracing::debug!("{}: candidate {checked} refused: {}", at.id, p.detail);
            reasons.add_problem(p);
            None
        }
    }
}

/// The repository's bunny as a study's first test view sees it (256 px), for the
/// placements' unit tests.
#[cfg(test)]
pub(crate) struct Bunny {
    pub(crate) recipe: Recipe,
    pub(crate) view: View,
    pub(crate) context: ViewContext,
}

#[cfg(test)]
impl Bunny {
    pub(crate) fn new() -> Bunny {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let recipe = Recipe::from_json(r#"{"models": ["models/bunny.obj"], "size": [256, 256]}"#).expect("a recipe");
        let model = diaphane_renderer::ModelRoot::new(root)
            .load("models/bunny.obj")
            .expect("the repository's bunny");
        let view = test_views(&recipe)[0].clone();
        let spec = view_spec("models/bunny.obj", recipe.size, recipe.zoom, &view);
        let context = ViewContext::new(model, spec, &recipe.fairness).expect("a view of the bunny");
        Bunny { recipe, view, context }
    }

    /// Scene `id` of this view, in the recipe's study.
    pub(crate) fn at<'a>(&'a self, id: &'a str) -> SceneId<'a> {
        SceneId::new(id, "bunny", &self.view, &self.recipe, &self.recipe.methods)
    }

    /// What `place` makes of scene `id`: it must be placed, and pass the import check
    /// run again from scratch.
    pub(crate) fn placed(
        &self,
        id: &str,
        place: impl FnOnce(&ViewContext, &SceneId<'_>, &Fairness) -> std::result::Result<PackageScene, Rejection>,
    ) -> PackageScene {
        let s =
            place(&self.context, &self.at(id), &self.recipe.fairness).unwrap_or_else(|r| panic!("{id}: {}", r.reason));
        let against = Against {
            model: &self.context.model,
            methods: &self.recipe.methods,
            fairness: &self.recipe.fairness,
            map: &self.context.map,
            geometry: &self.context.geometry,
        };
        if let Err(e) = verify_scene(&s, &against) {
            panic!("{id} fails the import check: {e:?}");
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn surface(depth: f64, second_depth: f64) -> FirstSurface {
        FirstSurface {
            depth,
            back_depth: second_depth,
            second_depth,
            normal: DVec3::Z,
            mesh: 0,
            samples: 2,
        }
    }

    #[test]
    fn one_layer_limit_is_the_shallowest_second_surface_less_the_margin() {
        let under = [surface(1.0, 2.0), surface(1.2, 1.6), surface(0.9, 3.0)];
        assert_eq!(one_layer_limit(&under, 0.1), 1.5);
        // Where the two surfaces are closer than the margin, the first one limits.
        assert_eq!(one_layer_limit(&[surface(1.0, 1.05)], 0.1), 1.0);
        // No pixel under the label: nothing limits it.
        assert_eq!(one_layer_limit(&[], 0.1), f64::INFINITY);
    }

    #[test]
    fn quantile_takes_the_nearest_rank_and_clamps_q() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.0), 1.0);
        assert_eq!(quantile(&v, 1.0), 5.0);
        assert_eq!(quantile(&v, 0.5), 3.0);
        assert_eq!(quantile(&v, -3.0), 1.0);
        assert_eq!(quantile(&v, 7.0), 5.0);
        assert_eq!(quantile(&[4.0], 0.3), 4.0);
    }

    #[test]
    fn no_crossing_offsets_where_the_ranges_leave_no_margin() {
        let f = Fairness::default();
        let mut rng = Stream::new(1, "test");
        let m = f.min_label_offset;
        // Both ranges within the minimum offset of the surface: a label would merge with it.
        assert_eq!(
            crossing_offsets([(-m / 2.0, m / 2.0), (-m / 2.0, m / 2.0)], &f, &mut rng),
            None
        );
        // Equal single-valued ranges: the distances cannot differ by the margin.
        assert_eq!(
            crossing_offsets([(2.0 * m, 2.0 * m), (2.0 * m, 2.0 * m)], &f, &mut rng),
            None
        );
        // An empty or NaN range.
        assert_eq!(crossing_offsets([(1.0, 0.0), (0.0, 1.0)], &f, &mut rng), None);
        assert_eq!(crossing_offsets([(f64::NAN, 1.0), (0.0, 1.0)], &f, &mut rng), None);
    }

    proptest! {
        #[test]
        fn crossing_offsets_lie_in_their_ranges_and_differ_by_the_margin(
            a in -1.0f64..1.0, wa in 0.0f64..1.0, b in -1.0f64..1.0, wb in 0.0f64..1.0, seed in 0u64..1000,
        ) {
            let f = Fairness::default();
            let ranges = [(a, a + wa), (b, b + wb)];
            let mut rng = Stream::new(seed, "test");
            if let Some(o) = crossing_offsets(ranges, &f, &mut rng) {
                for (v, (lo, hi)) in o.iter().zip(ranges) {
                    prop_assert!(*v >= lo && *v <= hi, "{v} outside [{lo}, {hi}]");
                    prop_assert!(v.abs() >= f.min_label_offset);
                }
                prop_assert!((o[0].abs() - o[1].abs()).abs() >= f.depth_margin);
            }
        }
    }

    // Whole placements on the bunny: a shape scene, then a depth scene.

    #[test]
    fn a_shape_scene_is_fair_spaced_reproducible_and_passes_the_import_check() {
        let b = Bunny::new();
        let s = b.placed("bunny-v1-shape", |v, at, f| shape_scene(v, at, 3, "pear", f));
        let (f, view) = (&b.recipe.fairness, &b.context);
        // Three gauges on fair pixels, at least the spacing apart, in reading order.
        let g = &s.truth.gauges;
        assert_eq!((g.len(), s.gauge_position.len()), (3, 3));
        for (i, a) in g.iter().enumerate() {
            assert!(view.safe.contains(&(a.y as usize * view.map.width + a.x as usize)));
            assert!(
                a.edge_distance_px >= f.silhouette_margin_px && a.slant_deg <= f.max_slant_deg,
                "{a:?}"
            );
            let n = a.normal;
            assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() < 1e-9 && n[2] > 0.0);
            for b in &g[i + 1..] {
                let d = ((a.x as f64 - b.x as f64).powi(2) + (a.y as f64 - b.y as f64).powi(2)).sqrt();
                assert!(d >= f.gauge_spacing_px, "{d} px apart");
                assert!((a.y, a.x) <= (b.y, b.x), "reading order");
            }
        }
        // The label lies behind the visible surface under it, within the offset rules.
        let l = &s.truth.labels[0];
        assert_eq!((l.text.as_str(), l.side), ("pear", None));
        assert!(
            l.depth > l.surface_depth && l.depth - l.surface_depth <= f.max_behind,
            "{l:?}"
        );
        // The same seed places the same scene; another seed another one.
        let at = b.at("bunny-v1-shape");
        assert_eq!(shape_scene(view, &at, 3, "pear", f).unwrap(), s);
        let other = SceneId {
            seed: at.seed + 1,
            ..at
        };
        assert_ne!(shape_scene(view, &other, 3, "pear", f).unwrap(), s);
    }

    #[test]
    fn more_gauges_than_fit_are_refused_with_the_count_that_fits() {
        let b = Bunny::new();
        let e = shape_scene(&b.context, &b.at("bunny-v1-shape"), 5_000, "pear", &b.recipe.fairness).unwrap_err();
        assert!(e.reason.contains("of 5000 gauge points fit"), "{}", e.reason);
        assert_eq!(e.scene, "bunny-v1-shape");
    }

    #[test]
    fn a_depth_scene_names_the_closer_label_by_at_least_the_margin() {
        let bunny = Bunny::new();
        let s = bunny.placed("bunny-v1-depth-1", |v, at, f| depth_scene(v, at, ["pear", "plum"], f));
        let f = &bunny.recipe.fairness;
        let [a, b] = [&s.truth.labels[0], &s.truth.labels[1]];
        // Side by side, the gap between their boxes at least the recipe's.
        let (left, right) = if a.bbox[0] < b.bbox[0] { (a, b) } else { (b, a) };
        assert!(
            right.bbox[0] - left.bbox[2] >= f.left_right_gap_px,
            "{:?} {:?}",
            left.bbox,
            right.bbox
        );
        assert_eq!((left.side, right.side), (Some(Side::Left), Some(Side::Right)));
        // Each crosses its surface within the limits; their distances differ by the margin.
        for l in [a, b] {
            assert!(((l.depth - l.surface_depth).abs() - l.surface_distance).abs() < 1e-12);
            assert!(l.depth - l.surface_depth <= f.max_behind && l.surface_depth - l.depth <= f.max_in_front);
        }
        assert!((a.surface_distance - b.surface_distance).abs() >= f.depth_margin);
        let closer = if left.surface_distance < right.surface_distance {
            Side::Left
        } else {
            Side::Right
        };
        assert_eq!(s.closer, Some(closer));
        assert_eq!(
            (s.left_text.as_deref(), s.right_text.as_deref()),
            (Some(left.text.as_str()), Some(right.text.as_str()))
        );
        let again = depth_scene(&bunny.context, &bunny.at("bunny-v1-depth-1"), ["pear", "plum"], f).unwrap();
        assert_eq!(again, s, "reproducible");
    }
}
