//! Shape scenes: one label just behind the visible surface and fair gauge points.

use super::*;

/// A shape scene: one label (whose text the participant retypes) just behind the
/// visible surface, and `gauges` fair gauge points spread by Poisson-disk dart throwing.
pub(crate) fn shape_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    gauges: u32,
    word: &str,
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let id = at.id;
    let mut rng = Stream::new(at.seed, id);
    let mut reasons = Reasons::default();
    if let Some(r) = view.unusable(id, 1) {
        return Err(r);
    }
    let extent = match view.label_extent(word, fairness.label_height_px) {
        Ok(extent) => extent,
        Err(e) => {
            return Err(Rejection {
                scene: id.into(),
                reason: format!("the label cannot be laid out: {e}"),
            });
        }
    };
    let anchors = view.anchors_for(extent);
    if anchors.is_empty() {
        return Err(Rejection {
            scene: id.into(),
            reason: format!("no fair pixel leaves room for the label {word:?} inside the image and over the model"),
        });
    }
    let (mut attempts, mut checked) = (0, 0);
    while attempts < fairness.attempts && checked < MAX_CHECKED_CANDIDATES {
        attempts += 1;
        let anchor = anchors[rng.index(anchors.len())];
        // Just behind the visible surface over the label's whole box: hidden by the opaque
        // method, readable through a transparent object (thesis fig. 5.1, sec. 5.2).
        let Some(under) = view.surface_under(anchor, extent) else {
            reasons.add("the label's box is not wholly over the model");
            continue;
        };
        // Behind the first surface everywhere; in front of the second where the surface
        // allows it (then a transparent object shows it through one layer), else as close
        // behind the first as the offset rules allow (the rendered check decides).
        let m = fairness.min_label_offset;
        let deepest = under.iter().map(|f| f.depth).fold(f64::NEG_INFINITY, f64::max);
        let back = under.iter().map(|f| f.back_depth).fold(f64::INFINITY, f64::min);
        let (lo, mut hi) = (deepest + m * TEXT_LABEL_BEHIND.0, deepest + m * TEXT_LABEL_BEHIND.1);
        let one_layer = one_layer_limit(&under, m);
        if one_layer > lo {
            hi = hi.min(one_layer);
        }
        if !(hi < back) {
            reasons.add("the model is too thin there to hide a label behind its surface");
            continue;
        }
        let depth = rng.range(lo, hi);
        let offset = depth - view.surface(anchor).depth;
        if offset > fairness.max_behind {
            reasons.add("the surface under the label is too uneven to hide it just behind");
            continue;
        }
        let (label, depth, surface) = view.label_at(word, anchor, offset, fairness.label_height_px);
        let Ok((spec, scene)) = view.with_labels(vec![label]) else {
            reasons.add("the label could not be laid out");
            continue;
        };
        let placed = &scene.labels[0];
        if let Some(p) = label_problem(placed, spec.size, fairness) {
            reasons.add(p);
            continue;
        }
        let boxes = [placed.bbox.expect("checked")];
        // Every fair pixel in a random order; accept those far enough from all taken.
        let mut order = view.safe.clone();
        rng.shuffle(&mut order);
        let mut taken: Vec<GaugeTruth> = Vec::new();
        let spacing2 = fairness.gauge_spacing_px * fairness.gauge_spacing_px;
        for i in order {
            if taken.len() == gauges as usize {
                break;
            }
            let (x, y) = ((i % view.map.width) as i64, (i / view.map.width) as i64);
            let far = taken.iter().all(|t| {
                let (dx, dy) = (t.x as f64 - x as f64, t.y as f64 - y as f64);
                dx * dx + dy * dy >= spacing2
            });
            if far && let Ok(t) = check_gauge(&view.map, x, y, &boxes, fairness) {
                taken.push(t);
            }
        }
        if taken.len() < gauges as usize {
            reasons.add(format!("only {} of {gauges} gauge points fit", taken.len()));
            continue;
        }
        // Reading order (top to bottom, then left to right) makes packages easy to read;
        // the study shows them in its own order.
        taken.sort_by_key(|t| (t.y, t.x));
        let mut s = base_scene(at, Task::Shape, spec);
        s.gauge_position = taken.iter().map(|t| Pixel { x: t.x, y: t.y }).collect();
        s.truth = Truth {
            gauges: taken,
            labels: vec![label_truth(placed, anchor, view.map.width, depth, surface, None)],
        };
        checked += 1;
        if let Some(s) = accept_or_tally(view, at, fairness, s, checked, &mut reasons) {
            return Ok(s);
        }
    }
    Err(reasons.rejection(id, attempts, checked))
}
