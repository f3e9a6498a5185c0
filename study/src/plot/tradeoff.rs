//! The accuracy-against-time chart: one point per method, labels placed clear of each
//! other.

use super::*;

/// One method on the accuracy/time plane: its completion time and its accuracy, each
/// with an interval.
#[derive(Clone, Debug)]
pub struct TradeoffPoint {
    pub label: String,
    pub time: Bar,
    pub accuracy: Bar,
}

/// Width of a label's text, estimated (the server does not measure fonts): 12 px
/// sans-serif averages under 0.6 em a character.
pub(crate) fn text_width(text: &str) -> f64 {
    7.0 * text.chars().count() as f64
}

/// Height of a label's box: the font size and a little room.
pub(crate) const LABEL_HEIGHT: f64 = 15.0;

/// Where a point's label goes: its baseline's start (`x`, `y`) and `text-anchor`.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedLabel {
    pub x: f64,
    pub y: f64,
    pub anchor: &'static str,
}

impl PlacedLabel {
    /// The label's box, `(left, top, right, bottom)`.
    pub(crate) fn bounds(&self, width: f64) -> (f64, f64, f64, f64) {
        let left = match self.anchor {
            "end" => self.x - width,
            "middle" => self.x - width / 2.0,
            _ => self.x,
        };
        (left, self.y - LABEL_HEIGHT + 3.0, left + width, self.y + 3.0)
    }
}

pub(crate) fn overlap(a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)) -> f64 {
    let w = (a.2.min(b.2) - a.0.max(b.0)).max(0.0);
    let h = (a.3.min(b.3) - a.1.max(b.1)).max(0.0);
    w * h
}

/// Places one label beside each point (`anchors`, in SVG pixels) inside `area`
/// (`left, top, right, bottom`): for each point in turn the first of the positions
/// around it (beside it, then stacked further out) that overlaps no label placed
/// before, no point and nothing outside the area, else the one that overlaps least
/// (outside the area counts most).
pub fn place_labels(anchors: &[(f64, f64)], texts: &[String], area: (f64, f64, f64, f64)) -> Vec<PlacedLabel> {
    const GAP: f64 = 8.0;
    const STACK: usize = 4;
    // Beside the point on either side, above or below, then stacked further out (for
    // points that share a place, such as curves ending together).
    let candidates = |(x, y): (f64, f64)| {
        let mut c = Vec::with_capacity(4 * STACK + 2);
        for k in 0..STACK {
            let up = y - GAP + 2.0 - k as f64 * LABEL_HEIGHT;
            let down = y + GAP + 10.0 + k as f64 * LABEL_HEIGHT;
            c.push(PlacedLabel {
                x: x + GAP,
                y: up,
                anchor: "start",
            });
            c.push(PlacedLabel {
                x: x + GAP,
                y: down,
                anchor: "start",
            });
            c.push(PlacedLabel {
                x: x - GAP,
                y: up,
                anchor: "end",
            });
            c.push(PlacedLabel {
                x: x - GAP,
                y: down,
                anchor: "end",
            });
            if k == 0 {
                c.push(PlacedLabel {
                    x,
                    y: y - GAP - 2.0,
                    anchor: "middle",
                });
                c.push(PlacedLabel {
                    x,
                    y: y + GAP + 14.0,
                    anchor: "middle",
                });
            }
        }
        c
    };
    let markers: Vec<(f64, f64, f64, f64)> = anchors
        .iter()
        .map(|&(x, y)| (x - 6.0, y - 6.0, x + 6.0, y + 6.0))
        .collect();
    let mut placed: Vec<(PlacedLabel, (f64, f64, f64, f64))> = Vec::with_capacity(anchors.len());
    for (i, &p) in anchors.iter().enumerate() {
        let width = text_width(&texts[i]);
        let cost = |c: &PlacedLabel| {
            let b = c.bounds(width);
            let inside = overlap(b, area);
            let outside = (b.2 - b.0) * (b.3 - b.1) - inside;
            let labels: f64 = placed.iter().map(|(_, o)| overlap(b, *o)).sum();
            let points: f64 = markers.iter().map(|m| overlap(b, *m)).sum();
            100.0 * outside + labels + points
        };
        let best = candidates(p)
            .into_iter()
            .map(|c| (cost(&c), c))
            .fold(None::<(f64, PlacedLabel)>, |best, (k, c)| match best {
                Some((bk, _)) if bk <= k => best,
                _ => Some((k, c)),
            })
            .map(|(_, c)| c)
            .expect("candidates around every point");
        let b = best.bounds(width);
        placed.push((best, b));
    }
    placed.into_iter().map(|(l, _)| l).collect()
}

/// Accuracy (an error: lower is better) against completion time, one cross of
/// intervals per method — the trade-off the thesis reports for ghosting. Both axes
/// follow the data (times sit far from 0: an axis from 0 would crowd every method into
/// one corner), each as its [`ValueAxis`] says: times on a log axis.
pub fn tradeoff_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    points: &[TradeoffPoint],
    x_axis_kind: ValueAxis,
    y_axis_kind: ValueAxis,
) -> String {
    let shown: Vec<&TradeoffPoint> = points
        .iter()
        .filter(|p| p.time.estimate.is_some_and(f64::is_finite) && p.accuracy.estimate.is_some_and(f64::is_finite))
        .collect();
    let mut out = String::new();
    let top = open_svg(&mut out, title);
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, H - BOTTOM, top);
    let xaxis = Axis::fit(
        &spans_of(shown.iter().map(|p| &p.time)),
        x_axis_kind,
        false,
        x1 - x0,
        true,
    );
    let yaxis = Axis::fit(
        &spans_of(shown.iter().map(|p| &p.accuracy)),
        y_axis_kind,
        false,
        y0 - y1,
        false,
    );
    y_axis(&mut out, &yaxis, y_label, top);
    x_axis(&mut out, &xaxis, x_label, top);
    let labels: Vec<String> = shown
        .iter()
        .map(|p| format!("{} (n = {})", p.label, p.accuracy.n))
        .collect();
    let centre = |p: &TradeoffPoint| {
        (
            xaxis.map(p.time.estimate.unwrap_or(0.0), x0, x1),
            yaxis.map(p.accuracy.estimate.unwrap_or(0.0), y0, y1),
        )
    };
    let anchors: Vec<(f64, f64)> = shown.iter().map(|p| centre(p)).collect();
    let placed = place_labels(&anchors, &labels, (x0, y1, x1, y0));
    let mut clipped = false;
    let ends = |b: &Bar| match (b.low, b.high) {
        (Some(lo), Some(hi)) if lo.is_finite() && hi.is_finite() => Some((lo, hi)),
        _ => None,
    };
    for (i, p) in shown.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let (cx, cy) = centre(p);
        let time = ends(&p.time).map(|(lo, hi)| (lo, hi, xaxis.below(lo), xaxis.above(hi)));
        let accuracy = ends(&p.accuracy).map(|(lo, hi)| (lo, hi, yaxis.below(lo), yaxis.above(hi)));
        let time_cut = time.is_some_and(|t| t.2 || t.3);
        let accuracy_cut = accuracy.is_some_and(|a| a.2 || a.3);
        clipped |= time_cut || accuracy_cut;
        let _ = write!(
            out,
            r#"<g class="method" data-label="{}"{}{} stroke="{colour}" stroke-width="2">"#,
            escape(&p.label),
            if time_cut { r#" data-time-clipped="1""# } else { "" },
            if accuracy_cut {
                r#" data-accuracy-clipped="1""#
            } else {
                ""
            },
        );
        if let Some((lo, hi, cut_lo, cut_hi)) = time {
            let (xl, xh) = (xaxis.map(lo, x0, x1), xaxis.map(hi, x0, x1));
            let _ = write!(out, r#"<line x1="{xl:.2}" x2="{xh:.2}" y1="{cy:.2}" y2="{cy:.2}"/>"#);
            if cut_lo {
                arrowhead(&mut out, xl, cy, '<', colour);
            }
            if cut_hi {
                arrowhead(&mut out, xh, cy, '>', colour);
            }
        }
        if let Some((lo, hi, cut_lo, cut_hi)) = accuracy {
            let (yl, yh) = (yaxis.map(lo, y0, y1), yaxis.map(hi, y0, y1));
            let _ = write!(out, r#"<line x1="{cx:.2}" x2="{cx:.2}" y1="{yl:.2}" y2="{yh:.2}"/>"#);
            if cut_lo {
                arrowhead(&mut out, cx, yl, 'v', colour);
            }
            if cut_hi {
                arrowhead(&mut out, cx, yh, '^', colour);
            }
        }
        let l = &placed[i];
        let _ = write!(
            out,
            r#"<circle cx="{cx:.2}" cy="{cy:.2}" r="5" fill="{colour}"/></g><text class="label" x="{:.2}" y="{:.2}" text-anchor="{}" fill="{colour}" stroke="white" stroke-width="3" paint-order="stroke">{}</text>"#,
            l.x,
            l.y,
            l.anchor,
            escape(&labels[i])
        );
    }
    if shown.is_empty() {
        no_data(&mut out, W / 2.0, H / 2.0);
    }
    if clipped {
        clipped_note(
            &mut out,
            "An arrow: that interval runs on past the axis (its ends are in the table).",
        );
    }
    out.push_str("</svg>");
    out
}
