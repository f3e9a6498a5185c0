//! Depth scenes: two labels, each crossing its visible surface, at distances that
//! differ by at least the margin.

use super::*;

/// A depth scene: two labels side by side over the model, each crossing its visible
/// surface, whose distances to that surface (at their centres) differ by at least the
/// margin.
pub(crate) fn depth_scene(
    view: &ViewContext,
    at: &SceneId<'_>,
    words: [&str; 2],
    fairness: &Fairness,
) -> std::result::Result<PackageScene, Rejection> {
    let id = at.id;
    let mut rng = Stream::new(at.seed, id);
    let mut reasons = Reasons::default();
    if let Some(r) = view.unusable(id, 2) {
        return Err(r);
    }
    let w = view.map.width;
    let mut extents = [(0.0, 0.0); 2];
    for k in 0..2 {
        extents[k] = view
            .label_extent(words[k], fairness.label_height_px)
            .map_err(|e| Rejection {
                scene: id.into(),
                reason: format!("the label {:?} cannot be laid out: {e}", words[k]),
            })?;
    }
    let candidates = extents.map(|e| view.anchors_for(e));
    if candidates.iter().any(|c| c.is_empty()) {
        return Err(Rejection {
            scene: id.into(),
            reason: "no fair pixel leaves room for both labels inside the image and over the model".into(),
        });
    }
    // Centres this far apart horizontally leave the gap between the two boxes.
    let apart = (extents[0].0 + extents[1].0) / 2.0 + fairness.left_right_gap_px + 1.0;
    // Anchors where a label crossing its surface can still lie far enough from it to be
    // the farther label of the pair: on a smooth stretch of surface every crossing label
    // is close to it. A sample of at most RELIEF_SAMPLES anchors per label is measured.
    let far_enough = fairness.depth_margin + fairness.min_label_offset;
    let deep = [0, 1].map(|k| {
        let step = candidates[k].len().div_ceil(RELIEF_SAMPLES).max(1);
        candidates[k]
            .iter()
            .step_by(step)
            .copied()
            .filter(|&i| view.relief(i, extents[k], fairness) >= far_enough)
            .collect::<Vec<usize>>()
    });
    let (mut attempts, mut checked) = (0, 0);
    while attempts < fairness.attempts && checked < MAX_CHECKED_CANDIDATES {
        attempts += 1;
        // One of the two (either, by a coin) is drawn where the surface has relief.
        let first_far = rng.unit() < 0.5;
        let pool = |k: usize, far: bool| {
            if far && !deep[k].is_empty() {
                &deep[k]
            } else {
                &candidates[k]
            }
        };
        let firsts = pool(0, first_far);
        let a = firsts[rng.index(firsts.len())];
        let (xa, ya) = ((a % w) as f64, (a / w) as f64);
        // Side by side: clearly apart horizontally, and no more apart vertically than
        // horizontally, so that "left" and "right" describe them.
        let partners: Vec<usize> = pool(1, !first_far)
            .iter()
            .copied()
            .filter(|&b| {
                let (dx, dy) = (((b % w) as f64 - xa).abs(), ((b / w) as f64 - ya).abs());
                dx >= apart && dx >= dy
            })
            .collect();
        if partners.is_empty() {
            reasons.add("no room for the second label beside the first");
            continue;
        }
        let anchors = [a, partners[rng.index(partners.len())]];
        let (Some(u0), Some(u1)) = (
            view.surface_under(anchors[0], extents[0]),
            view.surface_under(anchors[1], extents[1]),
        ) else {
            reasons.add("a label's box is not wholly over the model");
            continue;
        };
        // Each label at a depth among those of the surface under its box, so that it
        // crosses the surface: the opaque method hides part of it and shows the rest,
        // the visibility discontinuity that method relies on (thesis sec. 5.2).
        let unders = [u0, u1];
        let sorted = unders.each_ref().map(|u| {
            let mut d: Vec<f64> = u.iter().map(|f| f.depth).collect();
            d.sort_by(f64::total_cmp);
            d
        });
        let offsets = crossing_offsets(
            [0, 1].map(|k| {
                let s = view.surface(anchors[k]).depth;
                let lo = quantile(&sorted[k], CROSSING_QUANTILES.0) - s;
                let hi = quantile(&sorted[k], CROSSING_QUANTILES.1) - s;
                // Within the recipe's range; and where the surface allows it, where it is
                // behind the first surface, in front of the second one (seen through one
                // layer of a transparent object).
                let (lo, hi) = (lo.max(-fairness.max_in_front), hi.min(fairness.max_behind));
                let one_layer = one_layer_limit(&unders[k], fairness.min_label_offset) - s;
                (lo, if one_layer > lo { hi.min(one_layer) } else { hi })
            }),
            fairness,
            &mut rng,
        );
        let Some(offsets) = offsets else {
            reasons.add("the surface under the labels is too even for distances that differ by the margin");
            continue;
        };
        let mut labels = Vec::new();
        let mut depths = Vec::new();
        for k in 0..2 {
            let (l, d, s) = view.label_at(words[k], anchors[k], offsets[k], fairness.label_height_px);
            labels.push(l);
            depths.push((d, s));
        }
        let Ok((spec, scene)) = view.with_labels(labels) else {
            reasons.add("the labels could not be laid out");
            continue;
        };
        if let Some(p) = scene.labels.iter().find_map(|l| label_problem(l, spec.size, fairness)) {
            reasons.add(p);
            continue;
        }
        let b = [0, 1].map(|k| scene.labels[k].bbox.expect("checked"));
        let (left, right) = if b[0][0] + b[0][2] <= b[1][0] + b[1][2] {
            (0, 1)
        } else {
            (1, 0)
        };
        if b[left][2] + fairness.left_right_gap_px > b[right][0] {
            reasons.add("the labels are not clearly left and right of each other");
            continue;
        }
        let sides = |k: usize| if k == left { Side::Left } else { Side::Right };
        let truths: Vec<LabelTruth> = [left, right]
            .into_iter()
            .map(|k| {
                label_truth(
                    &scene.labels[k],
                    anchors[k],
                    w,
                    depths[k].0,
                    depths[k].1,
                    Some(sides(k)),
                )
            })
            .collect();
        let closer = if truths[0].surface_distance < truths[1].surface_distance {
            Side::Left
        } else {
            Side::Right
        };
        let mut s = base_scene(at, Task::Depth, spec);
        s.left_text = Some(truths[0].text.clone());
        s.right_text = Some(truths[1].text.clone());
        s.closer = Some(closer);
        s.truth.labels = truths;
        checked += 1;
        if let Some(s) = accept_or_tally(view, at, fairness, s, checked, &mut reasons) {
            return Ok(s);
        }
    }
    Err(reasons.rejection(id, attempts, checked))
}
