//! Attention checks: instructed responses whose answer does not depend on the method.

use super::*;

/// Attention checks: the shape check's instruction, written on its stimulus, in the
/// study's language (`attention-shape` in `locales/*/server.ftl`).
pub fn shape_check_instruction(language: Language) -> String {
    diaphane_i18n::message(language, "attention-shape", &[])
}

/// The depth check's instruction, naming the label to choose (`attention-depth`).
pub fn depth_check_instruction(language: Language, word: &str) -> String {
    diaphane_i18n::message(language, "attention-depth", &[("word", diaphane_i18n::Arg::Text(word))])
}

/// A depth check's other label floats this far (fitted units) in front of the nearest
/// surface under its box, and at least [`ATTENTION_MIN_CLEARANCE`]: clearly in front,
/// readable in every method.
pub const ATTENTION_LABEL_IN_FRONT: f64 = 0.3;
pub const ATTENTION_MIN_CLEARANCE: f64 = 0.15;
/// Placements tried for one attention check.
pub(crate) const ATTENTION_ATTEMPTS: u32 = 8;
/// An attention check's gauge and labels lie above this share of the image's height:
/// the page writes the instruction across the bottom.
pub const ATTENTION_NOTE_TOP: f64 = 0.75;
/// Gauge pixels tried for one shape check.
pub(crate) const ATTENTION_GAUGE_CANDIDATES: usize = 64;

/// A shape attention check: one fair gauge point on the view's model, no label, and the
/// instruction to point the gauge at the viewer — the answer, `[0, 0, 1]`, whatever the
/// surface there. An instructed response, so that passing it does not depend on the
/// method under test (a check that were harder in one method would exclude more of that
/// method's participants and bias the comparison between methods).
pub(crate) fn attention_shape_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let mut rng = Stream::new(at.seed, at.id);
    let mut reasons = Reasons::default();
    let w = view.map.width;
    // Above the bottom quarter, where the page writes the instruction.
    let mut order: Vec<usize> = view
        .safe
        .iter()
        .copied()
        .filter(|&i| (i / w) as f64 <= ATTENTION_NOTE_TOP * view.map.height as f64)
        .collect();
    rng.shuffle(&mut order);
    let mut checked = 0;
    for i in order.into_iter().take(ATTENTION_GAUGE_CANDIDATES) {
        let Ok(mut t) = check_gauge(&view.map, (i % w) as i64, (i / w) as i64, &[], fairness) else {
            reasons.add("the gauge point is unfair");
            continue;
        };
        t.normal = [0.0, 0.0, 1.0];
        (t.slant_deg, t.tilt_deg) = slant_tilt_deg(t.normal);
        let mut s = base_scene(at, Task::Shape, view.spec.clone());
        s.gauge_position = vec![Pixel { x: t.x, y: t.y }];
        s.truth.gauges = vec![t];
        s.attention_check = true;
        s.instruction = Some(shape_check_instruction(at.language));
        checked += 1;
        if let Some(s) = accept_or_tally(view, at, fairness, s, checked, &mut reasons) {
            return Ok(s);
        }
    }
    Err(reasons.rejection(at.id, ATTENTION_GAUGE_CANDIDATES as u32, checked))
}

/// A depth attention check: a depth scene placed as any other, whose farther label is
/// then moved clearly in front of the surface (readable in every method), with the
/// instruction to choose the closer one by name. The answer follows from the geometry
/// as in every depth scene, and the instruction gives it away on purpose.
pub(crate) fn attention_depth_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    words: [&str; 2],
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let mut last = String::new();
    for attempt in 0..ATTENTION_ATTEMPTS {
        // Each attempt its own random stream; the scene keeps the check's id.
        let id = format!("{}#{attempt}", at.id);
        let tried = SceneId { id: &id, ..*at };
        match depth_scene(view, &tried, words, fairness) {
            Ok(s) => match label_in_front(view, at, fairness, s) {
                Ok(s) => return Ok(s),
                Err(why) => last = why,
            },
            Err(r) => last = r.reason,
        }
    }
    Err(Rejection {
        scene: at.id.into(),
        reason: format!("no attention check could be placed in {ATTENTION_ATTEMPTS} attempts; the last: {last}"),
    })
}

/// The depth scene `s` with its farther label moved clearly in front of the surface,
/// made an attention check (see [`attention_depth_scene`]), and checked.
pub(crate) fn label_in_front(
    view: &ViewContext,
    at: &SceneId<'_>,
    fairness: &Fairness,
    mut s: PackageScene,
) -> std::result::Result<PackageScene, String> {
    let closer = s.closer.ok_or("a depth scene without an answer")?;
    let (near, far) = {
        let find = |side| s.truth.labels.iter().find(|t| t.side == Some(side)).cloned();
        let other = if closer == Side::Left { Side::Right } else { Side::Left };
        (
            find(closer).ok_or("no closer label")?,
            find(other).ok_or("no farther label")?,
        )
    };
    let w = view.map.width;
    let anchor = far.anchor.y as usize * w + far.anchor.x as usize;
    let extent = view
        .label_extent(&far.text, fairness.label_height_px)
        .map_err(|e| e.to_string())?;
    let under = view
        .surface_under(anchor, extent)
        .ok_or("the label's box is not over the model")?;
    let nearest = under.iter().map(|f| f.depth).fold(f64::INFINITY, f64::min);
    let at_anchor = view.surface(anchor).depth;
    // In front of the nearest surface under it, and farther from the surface than the
    // closer label by twice the margin; never in front of the bounding sphere (the near
    // clip plane sits just outside it).
    let (distance, _) = view.spec.camera.distance_and_half_extent();
    let depth = (nearest - ATTENTION_LABEL_IN_FRONT)
        .min(at_anchor - near.surface_distance - 2.0 * fairness.depth_margin)
        .max(distance - 1.0 + fairness.min_label_offset);
    if nearest - depth < ATTENTION_MIN_CLEARANCE {
        return Err("the surface is too close to the front of the view to float a label before it".into());
    }
    let (moved, depth, surface) = view.label_at(&far.text, anchor, depth - at_anchor, fairness.label_height_px);
    let labels = s
        .spec
        .labels
        .iter()
        .map(|l| if l.text == far.text { moved.clone() } else { l.clone() })
        .collect();
    let (spec, scene) = view.with_labels(labels).map_err(|e| e.to_string())?;
    let placed = scene
        .labels
        .iter()
        .find(|l| l.text == far.text)
        .ok_or("the moved label is gone")?;
    if let Some(p) = label_problem(placed, spec.size, fairness) {
        return Err(p.into());
    }
    let note = ATTENTION_NOTE_TOP * f64::from(spec.size[1]);
    if scene.labels.iter().any(|l| l.bbox.is_none_or(|b| b[3] > note)) {
        return Err("a label lies where the page writes the instruction".into());
    }
    let moved_truth = label_truth(placed, anchor, w, depth, surface, far.side);
    for t in &mut s.truth.labels {
        if t.text == far.text {
            *t = moved_truth.clone();
        }
    }
    s.spec = spec;
    s.id = at.id.to_string();
    s.attention_check = true;
    s.instruction = Some(depth_check_instruction(at.language, &near.text));
    accept(view, at, fairness, s).map_err(|p| p.detail)
}

/// Where a part's `k` attention checks go among its `n` test trials: distinct numbers
/// of test trials each follows, in 1..=n (never first in the part), ascending; at most
/// `n` of them. Seeded by the recipe's seed and the part.
pub fn attention_places(seed: u64, task: Task, n: usize, k: u32) -> Vec<u32> {
    let mut rng = Stream::new(
        seed,
        if task == Task::Shape {
            "attention-shape"
        } else {
            "attention-depth"
        },
    );
    let mut after: Vec<u32> = (1..=n as u32).collect();
    rng.shuffle(&mut after);
    after.truncate((k as usize).min(n));
    after.sort_unstable();
    after
}

/// What a label of scene `s` must look like in method `m`: the thesis's demand by task,
/// except a depth check's label in front, which must be readable everywhere.
pub(crate) fn demand_for(s: &PackageScene, label: &str, m: &StudyMethod) -> Demand {
    let labels = s.spec.labels.len();
    match s.task {
        Task::Shape | Task::Text => Demand::text_label(m, labels),
        Task::Depth if is_attention_front(s, label) => Demand::Readable,
        Task::Depth => Demand::depth_label(m, labels),
    }
}

/// Whether `label` is a depth attention check's label in front: the one its
/// instruction names, which must be readable in every method.
pub(crate) fn is_attention_front(s: &PackageScene, label: &str) -> bool {
    let closer_text = match s.closer {
        Some(Side::Left) => s.left_text.as_deref(),
        Some(Side::Right) => s.right_text.as_deref(),
        None => None,
    };
    s.attention_check && s.task == Task::Depth && closer_text != Some(label)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn attention_checks_follow_distinct_test_trials_never_first() {
        for n in [1usize, 2, 5, 40] {
            for k in [0u32, 1, 3, 100] {
                let places = attention_places(7, Task::Depth, n, k);
                assert_eq!(places.len(), (k as usize).min(n), "n = {n}, k = {k}");
                assert!(
                    places.windows(2).all(|w| w[0] < w[1]),
                    "ascending and distinct: {places:?}"
                );
                assert!(places.iter().all(|&p| (1..=n as u32).contains(&p)), "{places:?}");
            }
        }
        assert!(attention_places(7, Task::Shape, 0, 3).is_empty());
    }

    #[test]
    fn attention_places_are_seeded_by_the_recipe_and_the_part() {
        assert_eq!(
            attention_places(7, Task::Shape, 40, 3),
            attention_places(7, Task::Shape, 40, 3)
        );
        let parts_differ =
            (0..20).any(|s| attention_places(s, Task::Shape, 40, 3) != attention_places(s, Task::Depth, 40, 3));
        let seeds_differ =
            (0..20).any(|s| attention_places(s, Task::Shape, 40, 3) != attention_places(s + 1, Task::Shape, 40, 3));
        assert!(parts_differ && seeds_differ);
    }
}
