//! Charts as SVG text, drawn on the server so that they read without JavaScript (the
//! dashboard inlines them; `…/plots/{part}/{variable}.svg` serves them alone): an
//! estimate with its interval per method (thesis figs. 5.6–5.10), and accuracy against
//! completion time per method, both with their intervals. Every label is escaped.

use diaphane_renderer::accuracy::AccuracyCase;
use std::fmt::Write;

/// One category of an interval chart.
#[derive(Clone, Debug)]
pub struct Bar {
    pub label: String,
    pub n: u64,
    pub estimate: Option<f64>,
    pub low: Option<f64>,
    pub high: Option<f64>,
}

/// Text made safe inside SVG/HTML elements and attributes.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// Round tick positions covering [lo, hi]: steps of 1, 2 or 5 × 10^k, about five.
pub fn ticks(lo: f64, hi: f64) -> Vec<f64> {
    if !(lo.is_finite() && hi.is_finite()) || hi <= lo {
        return vec![lo];
    }
    let raw = (hi - lo) / 5.0;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).floor() as i64;
    let last = (hi / step).ceil() as i64;
    (first..=last).map(|i| i as f64 * step).collect()
}

fn tick_label(x: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil() as usize
    };
    let s = format!("{x:.decimals$}");
    if s == "-0" { "0".into() } else { s }
}

/// A linear axis from the data's range, padded, with 0 included where the data allow.
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
}

impl Axis {
    fn new(values: impl Iterator<Item = f64>, include_zero: bool, clamp01: bool) -> Axis {
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        if !lo.is_finite() {
            (lo, hi) = (0.0, 1.0);
        }
        if include_zero {
            lo = lo.min(0.0);
            hi = hi.max(0.0);
        }
        if clamp01 {
            (lo, hi) = (0.0, 1.0);
        }
        if hi - lo < 1e-12 {
            hi = lo + 1.0;
        }
        let ticks = ticks(lo, hi);
        Axis {
            lo: *ticks.first().unwrap_or(&lo),
            hi: *ticks.last().unwrap_or(&hi),
            ticks,
        }
    }

    /// Maps a value to [a, b] (a at lo).
    fn map(&self, v: f64, a: f64, b: f64) -> f64 {
        a + (v - self.lo) / (self.hi - self.lo) * (b - a)
    }

    fn step(&self) -> f64 {
        if self.ticks.len() >= 2 {
            self.ticks[1] - self.ticks[0]
        } else {
            1.0
        }
    }
}

const W: f64 = 640.0;
const H: f64 = 360.0;
const LEFT: f64 = 76.0;
const RIGHT: f64 = 20.0;
const TOP: f64 = 40.0;
const BOTTOM: f64 = 76.0;

fn open_svg(out: &mut String, title: &str) {
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" height="{H}" role="img" aria-label="{t}" font-family="sans-serif" font-size="12"><title>{t}</title><rect width="{W}" height="{H}" fill="white"/><text x="{x}" y="22" text-anchor="middle" font-size="14" font-weight="bold">{t}</text>"#,
        t = escape(title),
        x = W / 2.0
    );
}

fn y_axis(out: &mut String, axis: &Axis, label: &str) {
    let (y0, y1) = (H - BOTTOM, TOP);
    let step = axis.step();
    for t in &axis.ticks {
        let y = axis.map(*t, y0, y1);
        let _ = write!(
            out,
            r##"<line x1="{LEFT}" x2="{x2}" y1="{y:.2}" y2="{y:.2}" stroke="#ddd"/><text x="{tx}" y="{ty:.2}" text-anchor="end">{l}</text>"##,
            x2 = W - RIGHT,
            tx = LEFT - 6.0,
            ty = y + 4.0,
            l = tick_label(*t, step)
        );
    }
    let _ = write!(
        out,
        r##"<line x1="{LEFT}" x2="{LEFT}" y1="{y0}" y2="{y1}" stroke="#333"/><text transform="translate(18 {cy}) rotate(-90)" text-anchor="middle">{l}</text>"##,
        cy = (y0 + y1) / 2.0,
        l = escape(label)
    );
}

/// A linear x axis along the bottom, with light grid lines, tick labels and its label.
fn x_axis(out: &mut String, axis: &Axis, label: &str) {
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, H - BOTTOM, TOP);
    let step = axis.step();
    for t in &axis.ticks {
        let x = axis.map(*t, x0, x1);
        let _ = write!(
            out,
            r##"<line x1="{x:.2}" x2="{x:.2}" y1="{y0}" y2="{y1}" stroke="#eee"/><text x="{x:.2}" y="{ty}" text-anchor="middle">{l}</text>"##,
            ty = y0 + 16.0,
            l = tick_label(*t, step)
        );
    }
    let _ = write!(
        out,
        r##"<line x1="{x0}" x2="{x1}" y1="{y0}" y2="{y0}" stroke="#333"/><text x="{cx}" y="{ty}" text-anchor="middle">{l}</text>"##,
        cx = (x0 + x1) / 2.0,
        ty = y0 + 40.0,
        l = escape(label)
    );
}

/// Series colours, told apart also in greyscale by their labels.
const COLOURS: [&str; 8] = [
    "#1f5fa8", "#c4411c", "#2e8b3e", "#7a3fa0", "#b8860b", "#444", "#0a8a8a", "#b03060",
];

/// The estimate and its interval per category (method), with n under each.
pub fn interval_chart(title: &str, y_label: &str, bars: &[Bar], rate: bool) -> String {
    let axis = Axis::new(
        bars.iter().flat_map(|b| [b.estimate, b.low, b.high]).flatten(),
        true,
        rate,
    );
    let mut out = String::new();
    open_svg(&mut out, title);
    y_axis(&mut out, &axis, y_label);
    let (y0, y1) = (H - BOTTOM, TOP);
    let _ = write!(
        out,
        r##"<line x1="{LEFT}" x2="{x2}" y1="{y0}" y2="{y0}" stroke="#333"/>"##,
        x2 = W - RIGHT
    );
    let slot = (W - LEFT - RIGHT) / bars.len().max(1) as f64;
    for (i, b) in bars.iter().enumerate() {
        let x = LEFT + slot * (i as f64 + 0.5);
        let _ = write!(
            out,
            r##"<text x="{x:.2}" y="{ly}" text-anchor="middle">{l}</text><text x="{x:.2}" y="{ny}" text-anchor="middle" fill="#555">n = {n}</text>"##,
            ly = y0 + 18.0,
            ny = y0 + 34.0,
            l = escape(&b.label),
            n = b.n
        );
        match b.estimate {
            None => {
                let _ = write!(
                    out,
                    r##"<text x="{x:.2}" y="{y:.2}" text-anchor="middle" fill="#999">no data</text>"##,
                    y = (y0 + y1) / 2.0
                );
            }
            Some(e) => {
                let ye = axis.map(e, y0, y1);
                if let (Some(lo), Some(hi)) = (b.low, b.high) {
                    let (ylo, yhi) = (axis.map(lo, y0, y1), axis.map(hi, y0, y1));
                    let _ = write!(
                        out,
                        r##"<g class="ci" data-label="{l}" data-low="{lo}" data-high="{hi}" stroke="#1f5fa8" stroke-width="2"><line x1="{x:.2}" x2="{x:.2}" y1="{ylo:.2}" y2="{yhi:.2}"/><line x1="{a:.2}" x2="{c:.2}" y1="{ylo:.2}" y2="{ylo:.2}"/><line x1="{a:.2}" x2="{c:.2}" y1="{yhi:.2}" y2="{yhi:.2}"/></g>"##,
                        l = escape(&b.label),
                        a = x - 8.0,
                        c = x + 8.0
                    );
                }
                let _ = write!(
                    out,
                    r##"<circle class="estimate" data-label="{l}" data-value="{e}" cx="{x:.2}" cy="{ye:.2}" r="5" fill="#1f5fa8"/>"##,
                    l = escape(&b.label)
                );
            }
        }
    }
    out.push_str("</svg>");
    out
}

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
fn text_width(text: &str) -> f64 {
    7.0 * text.chars().count() as f64
}

/// Height of a label's box: the font size and a little room.
const LABEL_HEIGHT: f64 = 15.0;

/// Where a point's label goes: its baseline's start (`x`, `y`) and `text-anchor`.
#[derive(Clone, Debug, PartialEq)]
pub struct PlacedLabel {
    pub x: f64,
    pub y: f64,
    pub anchor: &'static str,
}

impl PlacedLabel {
    /// The label's box, `(left, top, right, bottom)`.
    fn bounds(&self, width: f64) -> (f64, f64, f64, f64) {
        let left = match self.anchor {
            "end" => self.x - width,
            "middle" => self.x - width / 2.0,
            _ => self.x,
        };
        (left, self.y - LABEL_HEIGHT + 3.0, left + width, self.y + 3.0)
    }
}

fn overlap(a: (f64, f64, f64, f64), b: (f64, f64, f64, f64)) -> f64 {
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
/// intervals per method — the trade-off the thesis reports for ghosting.
pub fn tradeoff_chart(title: &str, x_label: &str, y_label: &str, points: &[TradeoffPoint], rate: bool) -> String {
    let shown: Vec<&TradeoffPoint> = points
        .iter()
        .filter(|p| p.time.estimate.is_some() && p.accuracy.estimate.is_some())
        .collect();
    // Both axes follow the data (completion times sit far from 0: an axis from 0 would
    // crowd every method into one corner).
    let xaxis = Axis::new(
        shown
            .iter()
            .flat_map(|p| [p.time.estimate, p.time.low, p.time.high])
            .flatten(),
        false,
        false,
    );
    let yaxis = Axis::new(
        shown
            .iter()
            .flat_map(|p| [p.accuracy.estimate, p.accuracy.low, p.accuracy.high])
            .flatten(),
        false,
        rate,
    );
    let mut out = String::new();
    open_svg(&mut out, title);
    y_axis(&mut out, &yaxis, y_label);
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, H - BOTTOM, TOP);
    x_axis(&mut out, &xaxis, x_label);
    let labels: Vec<String> = shown
        .iter()
        .map(|p| format!("{} (n = {})", p.label, p.accuracy.n))
        .collect();
    let anchors: Vec<(f64, f64)> = shown
        .iter()
        .map(|p| {
            (
                xaxis.map(p.time.estimate.unwrap_or(0.0), x0, x1),
                yaxis.map(p.accuracy.estimate.unwrap_or(0.0), y0, y1),
            )
        })
        .collect();
    let placed = place_labels(&anchors, &labels, (x0, y1, x1, y0));
    for (i, p) in shown.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let (tx, ay) = (p.time.estimate.unwrap_or(0.0), p.accuracy.estimate.unwrap_or(0.0));
        let (cx, cy) = (xaxis.map(tx, x0, x1), yaxis.map(ay, y0, y1));
        let _ = write!(
            out,
            r#"<g class="method" data-label="{}" stroke="{colour}" stroke-width="2">"#,
            escape(&p.label)
        );
        if let (Some(lo), Some(hi)) = (p.time.low, p.time.high) {
            let _ = write!(
                out,
                r#"<line x1="{:.2}" x2="{:.2}" y1="{cy:.2}" y2="{cy:.2}"/>"#,
                xaxis.map(lo, x0, x1),
                xaxis.map(hi, x0, x1)
            );
        }
        if let (Some(lo), Some(hi)) = (p.accuracy.low, p.accuracy.high) {
            let _ = write!(
                out,
                r#"<line x1="{cx:.2}" x2="{cx:.2}" y1="{:.2}" y2="{:.2}"/>"#,
                yaxis.map(lo, y0, y1),
                yaxis.map(hi, y0, y1)
            );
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
        let _ = write!(
            out,
            r##"<text x="{}" y="{}" text-anchor="middle" fill="#999">no data</text>"##,
            W / 2.0,
            H / 2.0
        );
    }
    out.push_str("</svg>");
    out
}

/// Curves of positive values on a logarithmic y axis against a linear x axis from 0
/// (the accuracy/time report: error against time per scene), with an optional dashed
/// horizontal line (a threshold).
pub fn line_chart(
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[(String, Vec<(f64, f64)>)],
    threshold: Option<f64>,
) -> String {
    let points = || {
        series
            .iter()
            .flat_map(|(_, p)| p.iter())
            .filter(|(x, y)| x.is_finite() && *y > 0.0 && y.is_finite())
    };
    let xaxis = Axis::new(points().map(|p| p.0), true, false);
    let logs: Vec<f64> = points().map(|p| p.1.log10()).chain(threshold.map(f64::log10)).collect();
    let (lo, hi) = logs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(*v), b.max(*v)));
    let (lo, hi) = if lo.is_finite() {
        (lo.floor(), hi.ceil().max(lo.floor() + 1.0))
    } else {
        (0.0, 1.0)
    };
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, H - BOTTOM, TOP);
    let ymap = |v: f64| y0 + (v.log10() - lo) / (hi - lo) * (y1 - y0);
    let mut out = String::new();
    open_svg(&mut out, title);
    for e in (lo as i32)..=(hi as i32) {
        let y = y0 + (f64::from(e) - lo) / (hi - lo) * (y1 - y0);
        let _ = write!(
            out,
            r##"<line x1="{x0}" x2="{x1}" y1="{y:.2}" y2="{y:.2}" stroke="#ddd"/><text x="{tx}" y="{ty:.2}" text-anchor="end">{l}</text>"##,
            tx = x0 - 6.0,
            ty = y + 4.0,
            l = escape(&format!("{}", 10f64.powi(e)))
        );
    }
    let _ = write!(
        out,
        r##"<line x1="{x0}" x2="{x0}" y1="{y0}" y2="{y1}" stroke="#333"/><text transform="translate(18 {cy}) rotate(-90)" text-anchor="middle">{l}</text>"##,
        cy = (y0 + y1) / 2.0,
        l = escape(y_label)
    );
    x_axis(&mut out, &xaxis, x_label);
    if let Some(t) = threshold {
        let y = ymap(t);
        let _ = write!(
            out,
            r##"<line class="threshold" x1="{x0}" x2="{x1}" y1="{y:.2}" y2="{y:.2}" stroke="#a11" stroke-dasharray="6 4"/>"##
        );
    }
    const COLOURS: [&str; 8] = [
        "#1f5fa8", "#c4411c", "#2e8b3e", "#7a3fa0", "#b8860b", "#444", "#0a8a8a", "#b03060",
    ];
    // Each series is labelled at its last point, placed clear of the other labels and
    // inside the plot.
    let mut ends: Vec<(usize, (f64, f64))> = Vec::new();
    for (i, (label, pts)) in series.iter().enumerate() {
        let colour = COLOURS[i % COLOURS.len()];
        let mut pts: Vec<&(f64, f64)> = pts
            .iter()
            .filter(|(x, y)| x.is_finite() && *y > 0.0 && y.is_finite())
            .collect();
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        let path: Vec<String> = pts
            .iter()
            .map(|(x, y)| format!("{:.2},{:.2}", xaxis.map(*x, x0, x1), ymap(*y)))
            .collect();
        let _ = write!(
            out,
            r#"<polyline class="series" data-label="{l}" fill="none" stroke="{colour}" stroke-width="2" points="{p}"/>"#,
            l = escape(label),
            p = path.join(" ")
        );
        if let Some(last) = pts.last() {
            ends.push((i, (xaxis.map(last.0, x0, x1), ymap(last.1))));
        }
    }
    let texts: Vec<String> = ends.iter().map(|(i, _)| series[*i].0.clone()).collect();
    let anchors: Vec<(f64, f64)> = ends.iter().map(|(_, p)| *p).collect();
    for ((i, _), (l, text)) in ends
        .iter()
        .zip(place_labels(&anchors, &texts, (x0, y1, x1, y0)).iter().zip(&texts))
    {
        let _ = write!(
            out,
            r#"<text class="label" x="{:.2}" y="{:.2}" text-anchor="{}" fill="{}" font-size="10" stroke="white" stroke-width="3" paint-order="stroke">{}</text>"#,
            l.x,
            l.y,
            l.anchor,
            COLOURS[i % COLOURS.len()],
            escape(text)
        );
    }
    out.push_str("</svg>");
    out
}

/// The error-against-time chart of one method: a curve per scene (and per strategy,
/// where more than one was measured).
pub fn budget_chart(cases: &[AccuracyCase], method: &str) -> String {
    let mut series: Vec<(String, Vec<(f64, f64)>)> = Vec::new();
    let several = cases.iter().any(|c| c.strategy != cases[0].strategy);
    for c in cases.iter().filter(|c| c.method == method) {
        // In units of 1/255, floored for the log axis (the exact point is 0).
        let y = (c.error.mean_abs * 255.0).max(0.01);
        let name = if several {
            format!("{} ({})", c.scene, c.strategy.trim_start_matches("gpu-"))
        } else {
            c.scene.clone()
        };
        match series.iter_mut().find(|(s, _)| *s == name) {
            Some((_, pts)) => pts.push((c.time_ms, y)),
            None => series.push((name, vec![(c.time_ms, y)])),
        }
    }
    line_chart(
        &format!("Layer budgets: error against time ({method})"),
        "time per stimulus (ms)",
        "mean absolute error (1/255, log; 0.01 = exact)",
        &series,
        Some(1.0),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bar(label: &str, n: u64, e: f64, lo: f64, hi: f64) -> Bar {
        Bar {
            label: label.into(),
            n,
            estimate: Some(e),
            low: Some(lo),
            high: Some(hi),
        }
    }

    #[test]
    fn ticks_are_round_and_cover_the_range() {
        assert_eq!(ticks(0.0, 1.0), vec![0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]);
        let t = ticks(3.0, 47.0);
        assert!(t[0] <= 3.0 && *t.last().unwrap() >= 47.0 && t.len() <= 7, "{t:?}");
        assert_eq!(ticks(5.0, 5.0), vec![5.0]);
        assert_eq!(ticks(f64::NAN, 1.0).len(), 1);
        assert_eq!(tick_label(0.6000000000000001, 0.2), "0.6");
        assert_eq!(tick_label(-0.0, 1.0), "0");
    }

    #[test]
    fn whiskers_sit_where_their_values_are() {
        let svg = interval_chart(
            "Angular error",
            "angular error (°)",
            &[
                bar("ghosting", 40, 20.0, 15.0, 25.0),
                bar("classic", 38, 30.0, 22.0, 38.0),
            ],
            false,
        );
        let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
        let groups: Vec<_> = doc
            .descendants()
            .filter(|n| n.attribute("class") == Some("ci"))
            .collect();
        assert_eq!(groups.len(), 2);
        let ys = |g: &roxmltree::Node| -> (f64, f64) {
            let l = g.children().find(|c| c.is_element()).unwrap();
            (
                l.attribute("y1").unwrap().parse().unwrap(),
                l.attribute("y2").unwrap().parse().unwrap(),
            )
        };
        let (a, b) = (ys(&groups[0]), ys(&groups[1]));
        // SVG y grows downwards: a higher value is drawn higher up.
        assert!(a.0 > a.1 && b.0 > b.1);
        assert!(b.1 < a.1 && b.0 < a.0 && (a.0 - a.1) < (b.0 - b.1));
        // The value scale is linear: 10 units span the same pixels in both whiskers.
        assert!(((a.0 - a.1) / 10.0 - (b.0 - b.1) / 16.0).abs() < 0.01);
        assert!(svg.contains("n = 40") && svg.contains("n = 38") && svg.contains("angular error (°)"));
    }

    #[test]
    fn labels_are_inert_and_missing_data_says_so() {
        let evil = "<script>alert(1)</script>\"'&";
        let svg = interval_chart(
            evil,
            evil,
            &[
                Bar {
                    label: evil.into(),
                    n: 0,
                    estimate: None,
                    low: None,
                    high: None,
                },
                bar("one", 1, 0.0, 0.0, 0.0),
            ],
            true,
        );
        assert!(!svg.contains("<script>"), "{svg}");
        roxmltree::Document::parse(&svg).expect("well-formed SVG");
        assert!(svg.contains("no data"));
        let t = tradeoff_chart(
            evil,
            "time",
            evil,
            &[TradeoffPoint {
                label: evil.into(),
                time: bar("t", 3, 1000.0, 900.0, 1200.0),
                accuracy: bar("a", 3, 0.2, 0.1, 0.4),
            }],
            true,
        );
        assert!(!t.contains("<script>"));
        let doc = roxmltree::Document::parse(&t).expect("well-formed SVG");
        assert_eq!(
            doc.descendants()
                .filter(|n| n.attribute("class") == Some("method"))
                .count(),
            1
        );
        assert!(tradeoff_chart("x", "y", "z", &[], false).contains("no data"));
    }

    /// Every label's box in a trade-off chart, read back from the SVG.
    fn label_boxes(svg: &str) -> Vec<(f64, f64, f64, f64)> {
        let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
        doc.descendants()
            .filter(|n| n.attribute("class") == Some("label"))
            .map(|n| {
                let l = PlacedLabel {
                    x: n.attribute("x").unwrap().parse().unwrap(),
                    y: n.attribute("y").unwrap().parse().unwrap(),
                    anchor: match n.attribute("text-anchor").unwrap() {
                        "end" => "end",
                        "middle" => "middle",
                        _ => "start",
                    },
                };
                l.bounds(text_width(n.text().unwrap_or_default()))
            })
            .collect()
    }

    /// `n` labels, none cut off by the SVG's edge, no two overlapping.
    fn assert_labels_clear(svg: &str, n: usize) {
        let boxes = label_boxes(svg);
        assert_eq!(boxes.len(), n);
        for (i, a) in boxes.iter().enumerate() {
            assert!(
                a.0 >= 0.0 && a.2 <= W && a.1 >= 0.0 && a.3 <= H,
                "label {i} clipped: {a:?}"
            );
            for b in &boxes[i + 1..] {
                assert_eq!(overlap(*a, *b), 0.0, "{a:?} and {b:?} collide");
            }
        }
    }

    #[test]
    fn tradeoff_labels_do_not_collide_and_axes_follow_the_data() {
        // What the dashboard showed: four methods close together at 1,000–1,400 ms, one
        // at the right edge whose label was clipped, and an x axis from 0.
        let point = |label: &str, t: f64, a: f64| TradeoffPoint {
            label: label.into(),
            time: bar("t", 12, t, t - 60.0, t + 60.0),
            accuracy: bar("a", 12, a, a - 2.0, a + 2.0),
        };
        let points = [
            point("ghosting", 1400.0, 24.0),
            point("classic", 1390.0, 24.5),
            point("labels-over", 1010.0, 30.0),
            point("opaque", 1020.0, 29.6),
        ];
        let svg = tradeoff_chart("Shape", "time (ms)", "angle error (°)", &points, false);
        assert_labels_clear(&svg, 4);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let ticks: Vec<f64> = doc
            .descendants()
            .filter(|n| {
                n.attribute("text-anchor") == Some("middle")
                    && n.attribute("y") == Some(&format!("{}", H - BOTTOM + 16.0))
            })
            .filter_map(|n| n.text()?.parse().ok())
            .collect();
        assert!(!ticks.is_empty());
        assert!(ticks[0] >= 800.0, "the time axis follows the data: {ticks:?}");
        assert!(*ticks.last().unwrap() <= 1600.0, "{ticks:?}");
    }

    proptest::proptest! {
        #[test]
        fn placed_labels_stay_inside_the_chart(points in proptest::collection::vec((0.0f64..1.0, 0.0f64..1.0), 1..6)) {
            let (x0, y1, x1, y0) = (LEFT, TOP, W - RIGHT, H - BOTTOM);
            let anchors: Vec<(f64, f64)> = points.iter().map(|(u, v)| (x0 + u * (x1 - x0), y0 + v * (y1 - y0))).collect();
            let texts: Vec<String> = (0..anchors.len()).map(|i| format!("method-{i} (n = 123)")).collect();
            let placed = place_labels(&anchors, &texts, (x0, y1, x1, y0));
            for (l, t) in placed.iter().zip(&texts) {
                let b = l.bounds(text_width(t));
                // Inside the whole SVG at least: never cut off.
                proptest::prop_assert!(b.0 >= 0.0 && b.2 <= W && b.1 >= 0.0 && b.3 <= H, "{:?}", b);
            }
        }
    }

    #[test]
    fn line_charts_put_lower_errors_lower() {
        let svg = line_chart(
            "e",
            "ms",
            "error",
            &[
                ("a<b".into(), vec![(1.0, 10.0), (4.0, 0.1), (2.0, 1.0)]),
                ("empty".into(), vec![]),
            ],
            Some(1.0),
        );
        let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
        let line = doc
            .descendants()
            .find(|n| n.attribute("class") == Some("series"))
            .unwrap();
        let ys: Vec<f64> = line
            .attribute("points")
            .unwrap()
            .split(' ')
            .map(|p| p.split(',').nth(1).unwrap().parse().unwrap())
            .collect();
        // Sorted by time; error falls, so y (downwards) grows, a decade per equal step.
        assert!(ys[0] < ys[1] && ys[1] < ys[2], "{ys:?}");
        assert!(((ys[1] - ys[0]) - (ys[2] - ys[1])).abs() < 0.01);
        let t = doc
            .descendants()
            .find(|n| n.attribute("class") == Some("threshold"))
            .unwrap();
        assert!(
            (t.attribute("y1").unwrap().parse::<f64>().unwrap() - ys[1]).abs() < 0.01,
            "the 1.0 line"
        );
        assert!(!svg.contains("a<b"));
        assert!(line_chart("x", "y", "z", &[], None).ends_with("</svg>"));
    }

    #[test]
    fn line_labels_at_one_end_point_do_not_collide() {
        // Three methods' budget curves that end at the same time and error (every
        // budget reaches the exact image): their labels sat on top of each other, past
        // the right edge.
        let curve = |e: f64| vec![(1.0, e), (5.0, e / 10.0), (9.0, 0.01)];
        let series: Vec<(String, Vec<(f64, f64)>)> = ["classic", "ghosting", "labels-over"]
            .iter()
            .zip([3.0, 2.0, 1.0])
            .map(|(l, e)| (l.to_string(), curve(e)))
            .collect();
        let svg = line_chart("budgets", "ms", "error", &series, Some(0.5));
        assert_labels_clear(&svg, 3);
    }
}
