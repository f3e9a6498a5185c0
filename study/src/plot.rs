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

/// Side of one panel of the budget chart, and the panels per row.
const PANEL_W: f64 = 360.0;
const PANEL_H: f64 = 230.0;
const PANELS_PER_ROW: usize = 3;
/// Height of the chart's title and axis legend above the panels.
const HEADER: f64 = 64.0;

/// The tag of a budget panel's threshold line.
const THRESHOLD_TAG: &str = "1/255";

/// Whether the polyline `curve` (its points drawn as dots of radius 2.5) comes within
/// the box (x0, y0, x1, y1): each segment is sampled every pixel or so.
fn curve_meets_box(curve: &[(f64, f64)], (bx0, by0, bx1, by1): (f64, f64, f64, f64)) -> bool {
    let near = |(x, y): (f64, f64), pad: f64| x >= bx0 - pad && x <= bx1 + pad && y >= by0 - pad && y <= by1 + pad;
    if curve.iter().any(|&p| near(p, 2.5)) {
        return true;
    }
    curve.windows(2).any(|w| {
        let ((ax, ay), (bx, by)) = (w[0], w[1]);
        let steps = ((bx - ax).abs().max((by - ay).abs()).ceil() as usize).clamp(1, 10_000);
        (0..=steps).any(|i| {
            let t = i as f64 / steps as f64;
            near((ax + t * (bx - ax), ay + t * (by - ay)), 1.0)
        })
    })
}

/// One scene's budgets: (budget, time, mean absolute error in 1/255), by budget.
struct BudgetPanel {
    title: String,
    points: Vec<(u32, f64, f64)>,
}

impl BudgetPanel {
    /// The exact render: the largest budget (the scene's depth complexity).
    fn exact(&self) -> Option<(u32, f64, f64)> {
        self.points.last().copied()
    }

    /// The first budget whose mean error is below 1/255 (what the accuracy report's
    /// summary calls the smallest sufficient budget; the exact render at worst).
    fn sufficient(&self) -> Option<(u32, f64, f64)> {
        self.points.iter().copied().find(|p| p.2 < 1.0).or(self.exact())
    }
}

/// What accuracy costs in time, for one method: a small panel per scene (and per
/// strategy, where more than one was measured), so that a small scene is as readable as
/// a large one. In each panel time is a share of that scene's exact render (linear, 0 to
/// 100 %), the mean absolute error is in 1/255 on a log axis (0.01 stands for exact),
/// the dashed line is 1/255, and the first budget below it is ringed and captioned with
/// its saving ("7 of 24 layers: 31 % of the exact time").
pub fn budget_chart(cases: &[AccuracyCase], method: &str) -> String {
    let mine: Vec<&AccuracyCase> = cases.iter().filter(|c| c.method == method).collect();
    let several = mine.iter().any(|c| c.strategy != mine[0].strategy);
    let mut panels: Vec<BudgetPanel> = Vec::new();
    for c in mine {
        let title = if several {
            format!("{} ({})", c.scene, c.strategy.trim_start_matches("gpu-"))
        } else {
            c.scene.clone()
        };
        // In units of 1/255, floored for the log axis (the exact point is 0).
        let point = (c.budget, c.time_ms, (c.error.mean_abs * 255.0).max(0.01));
        match panels.iter_mut().find(|p| p.title == title) {
            Some(p) => p.points.push(point),
            None => panels.push(BudgetPanel {
                title,
                points: vec![point],
            }),
        }
    }
    for p in &mut panels {
        p.points.sort_by_key(|q| q.0);
    }
    let cols = panels.len().clamp(1, PANELS_PER_ROW);
    let rows = panels.len().div_ceil(PANELS_PER_ROW).max(1);
    let (w, h) = (cols as f64 * PANEL_W, HEADER + rows as f64 * PANEL_H);
    let title = format!("Layer budgets: error against time ({method})");
    let mut out = String::new();
    let _ = write!(
        out,
        r##"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {w} {h}" width="{w}" height="{h}" role="img" aria-label="{t}" font-family="sans-serif" font-size="11"><title>{t}</title><rect width="{w}" height="{h}" fill="white"/><text class="label" x="{cx}" y="20" text-anchor="middle" font-size="13" font-weight="bold">{t}</text><text class="label" x="{cx}" y="38" text-anchor="middle" fill="#555">x: time as a share of the scene's exact render</text><text class="label" x="{cx}" y="54" text-anchor="middle" fill="#555">y: mean absolute error in 1/255 (log; 0.01: exact)</text>"##,
        t = escape(&title),
        cx = w / 2.0
    );
    if panels.is_empty() {
        let _ = write!(
            out,
            r##"<text x="{}" y="{}" text-anchor="middle" fill="#999">no data</text>"##,
            w / 2.0,
            h / 2.0
        );
    }
    for (i, p) in panels.iter().enumerate() {
        let ox = (i % PANELS_PER_ROW) as f64 * PANEL_W;
        let oy = HEADER + (i / PANELS_PER_ROW) as f64 * PANEL_H;
        budget_panel(&mut out, p, ox, oy);
    }
    out.push_str("</svg>");
    out
}

fn budget_panel(out: &mut String, p: &BudgetPanel, ox: f64, oy: f64) {
    let Some((depth, exact_ms, _)) = p.exact() else { return };
    // Room on the right for the last tick's label ("150 %").
    let (x0, x1, y0, y1) = (ox + 48.0, ox + PANEL_W - 30.0, oy + PANEL_H - 40.0, oy + 44.0);
    let share = |ms: f64| if exact_ms > 0.0 { 100.0 * ms / exact_ms } else { 100.0 };
    let xmax = p.points.iter().map(|q| share(q.1)).fold(100.0f64, f64::max);
    let xaxis = Axis::new([0.0, xmax].into_iter(), true, false);
    let hi = p
        .points
        .iter()
        .map(|q| q.2.log10())
        .fold(0.0f64, f64::max)
        .ceil()
        .max(1.0);
    let lo = -2.0;
    let ymap = |v: f64| y0 + (v.log10() - lo) / (hi - lo) * (y1 - y0);
    let xmap = |v: f64| xaxis.map(v, x0, x1);
    let _ = write!(
        out,
        r##"<g class="panel" data-scene="{s}"><rect x="{rx}" y="{ry}" width="{rw}" height="{rh}" fill="none" stroke="#eee"/><text class="label" x="{tx}" y="{ty}" font-weight="bold">{s} · {depth} layers</text>"##,
        s = escape(&p.title),
        rx = ox + 4.0,
        ry = oy + 4.0,
        rw = PANEL_W - 8.0,
        rh = PANEL_H - 8.0,
        tx = ox + 12.0,
        ty = oy + 20.0,
    );
    for e in (lo as i32)..=(hi as i32) {
        let y = ymap(10f64.powi(e));
        let _ = write!(
            out,
            r##"<line x1="{x0}" x2="{x1}" y1="{y:.2}" y2="{y:.2}" stroke="#eee"/><text x="{tx}" y="{ty:.2}" text-anchor="end" fill="#555">{l}</text>"##,
            tx = x0 - 4.0,
            ty = y + 4.0,
            l = escape(&format!("{}", 10f64.powi(e)))
        );
    }
    let step = xaxis.step();
    for t in &xaxis.ticks {
        let x = xmap(*t);
        let _ = write!(
            out,
            r##"<line x1="{x:.2}" x2="{x:.2}" y1="{y0}" y2="{y1}" stroke="#f2f2f2"/><text x="{x:.2}" y="{ty}" text-anchor="middle" fill="#555">{l} %</text>"##,
            ty = y0 + 14.0,
            l = tick_label(*t, step)
        );
    }
    let _ = write!(
        out,
        r##"<line x1="{x0}" x2="{x0}" y1="{y0}" y2="{y1}" stroke="#333"/><line x1="{x0}" x2="{x1}" y1="{y0}" y2="{y0}" stroke="#333"/><text x="{cx}" y="{ly}" text-anchor="middle" fill="#333">exact render: {exact_ms:.1} ms</text>"##,
        cx = (x0 + x1) / 2.0,
        ly = y0 + 30.0,
    );
    let ty = ymap(1.0);
    let curve: Vec<(f64, f64)> = p.points.iter().map(|q| (xmap(share(q.1)), ymap(q.2))).collect();
    // The line's tag goes at the right end, or at the left where the curve runs through
    // the right one (a fragment-list scene's budgets all sit near 100 %); a white halo
    // keeps it legible where the curve passes both.
    let tag_w = 6.0 * THRESHOLD_TAG.len() as f64;
    let right = (x1 - 2.0 - tag_w, ty - 12.0, x1 - 2.0, ty - 1.0);
    let left = (x0 + 2.0, ty - 12.0, x0 + 2.0 + tag_w, ty - 1.0);
    let (tx, anchor) = if curve_meets_box(&curve, right) && !curve_meets_box(&curve, left) {
        (x0 + 2.0, "start")
    } else {
        (x1 - 2.0, "end")
    };
    let _ = write!(
        out,
        r##"<line class="threshold" x1="{x0}" x2="{x1}" y1="{ty:.2}" y2="{ty:.2}" stroke="#a11" stroke-dasharray="6 4"/><text class="threshold-tag" x="{tx}" y="{tly:.2}" text-anchor="{anchor}" fill="#a11" font-size="10" stroke="white" stroke-width="3" paint-order="stroke">{THRESHOLD_TAG}</text>"##,
        tly = ty - 3.0,
    );
    let path: Vec<String> = curve.iter().map(|(x, y)| format!("{x:.2},{y:.2}")).collect();
    let _ = write!(
        out,
        r##"<polyline class="series" data-label="{l}" fill="none" stroke="#1f5fa8" stroke-width="2" points="{pts}"/>"##,
        l = escape(&p.title),
        pts = path.join(" ")
    );
    for q in &p.points {
        let _ = write!(
            out,
            r##"<circle class="budget" data-budget="{b}" cx="{:.2}" cy="{:.2}" r="2.5" fill="#1f5fa8"/>"##,
            xmap(share(q.1)),
            ymap(q.2),
            b = q.0
        );
    }
    if let Some((b, ms, err)) = p.sufficient() {
        let caption = format!("{b} of {depth} layers: {:.0} % of the exact time", share(ms));
        let _ = write!(
            out,
            r##"<circle class="sufficient" data-budget="{b}" cx="{:.2}" cy="{:.2}" r="6" fill="none" stroke="#c4411c" stroke-width="2"/><text class="label caption" x="{cx}" y="{cy}" fill="#c4411c">{c}</text>"##,
            xmap(share(ms)),
            ymap(err),
            cx = ox + 12.0,
            cy = oy + 36.0,
            c = escape(&caption)
        );
    }
    out.push_str("</g>");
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

    /// A text element's position, read back from the SVG.
    fn placed(n: &roxmltree::Node) -> PlacedLabel {
        PlacedLabel {
            x: n.attribute("x").unwrap().parse().unwrap(),
            y: n.attribute("y").unwrap().parse().unwrap(),
            anchor: match n.attribute("text-anchor") {
                Some("end") => "end",
                Some("middle") => "middle",
                _ => "start",
            },
        }
    }

    /// Every label's box in a trade-off chart, read back from the SVG.
    fn label_boxes(svg: &str) -> Vec<(f64, f64, f64, f64)> {
        let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
        doc.descendants()
            .filter(|n| n.attribute("class") == Some("label"))
            .map(|n| placed(&n).bounds(text_width(n.text().unwrap_or_default())))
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

    fn case(scene: &str, budget: u32, ms: f64, error_255: f64) -> AccuracyCase {
        AccuracyCase {
            scene: scene.into(),
            method: "classic".into(),
            size: 512,
            budget,
            layers: budget,
            complete: false,
            time_ms: ms,
            timing: "wall",
            strategy: "gpu-fragment-list".into(),
            error: diaphane_renderer::accuracy::ImageError {
                mean_abs: error_255 / 255.0,
                max_abs: error_255 / 255.0,
                psnr_db: None,
                pixels_off_pct: 0.0,
            },
        }
    }

    /// Every `class="label"` text's box and the SVG's size.
    fn boxes_and_size(svg: &str) -> (Vec<(f64, f64, f64, f64)>, f64, f64) {
        let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
        let root = doc.root_element();
        let (w, h) = (
            root.attribute("width").unwrap().parse().unwrap(),
            root.attribute("height").unwrap().parse().unwrap(),
        );
        let boxes = doc
            .descendants()
            .filter(|n| n.attribute("class").is_some_and(|c| c.split(' ').any(|c| c == "label")))
            .map(|n| placed(&n).bounds(text_width(n.text().unwrap_or_default())))
            .collect();
        (boxes, w, h)
    }

    #[test]
    fn budget_charts_give_each_scene_a_panel_with_its_saving() {
        // A small fast scene next to a deep slow one: on one linear time axis the small
        // one was crushed into the first pixels and every curve label piled up.
        let mut cases = Vec::new();
        for (b, ms, e) in [
            (1, 2.0, 30.0),
            (2, 2.5, 4.0),
            (3, 3.0, 0.6),
            (4, 3.5, 0.2),
            (6, 4.0, 0.0),
        ] {
            cases.push(case("bunny", b, ms, e));
        }
        for b in 1..=24u32 {
            let e = if b < 7 {
                50.0 / b as f64
            } else if b < 24 {
                0.9 / b as f64
            } else {
                0.0
            };
            cases.push(case("hiv-protease", b, 40.0 * b as f64, e));
        }
        cases.push(case("other-method", 1, 1.0, 1.0));
        cases.last_mut().unwrap().method = "ghosting".into();
        let svg = budget_chart(&cases, "classic");
        let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
        let panels: Vec<_> = doc
            .descendants()
            .filter(|n| n.attribute("class") == Some("panel"))
            .collect();
        assert_eq!(panels.len(), 2, "one panel per scene of this method");
        let caption = |p: &roxmltree::Node| {
            p.descendants()
                .find(|n| n.attribute("class") == Some("label caption"))
                .and_then(|n| n.text())
                .unwrap()
                .to_string()
        };
        // bunny: budget 3 is the first below 1/255, at 3 of 4 ms; hiv: budget 7.
        assert_eq!(caption(&panels[0]), "3 of 6 layers: 75 % of the exact time");
        assert_eq!(caption(&panels[1]), "7 of 24 layers: 29 % of the exact time");
        let ring = |p: &roxmltree::Node| {
            p.descendants()
                .find(|n| n.attribute("class") == Some("sufficient"))
                .map(|n| n.attribute("data-budget").unwrap().to_string())
                .unwrap()
        };
        assert_eq!((ring(&panels[0]), ring(&panels[1])), ("3".into(), "7".into()));
        // Within a panel, time runs left to right over the share of its own exact time:
        // the exact point sits at the 100 % tick whatever the scene's milliseconds.
        for p in &panels {
            let xs: Vec<f64> = p
                .descendants()
                .filter(|n| n.attribute("class") == Some("budget"))
                .map(|n| n.attribute("cx").unwrap().parse().unwrap())
                .collect();
            assert!(xs.windows(2).all(|w| w[0] < w[1]), "{xs:?}");
            let tick = p
                .descendants()
                .find(|n| n.text() == Some("100 %"))
                .map(|n| n.attribute("x").unwrap().parse::<f64>().unwrap())
                .unwrap();
            assert!((xs.last().unwrap() - tick).abs() < 0.01);
        }
        // Every text of a panel (ticks included) stays inside its panel's frame.
        for p in &panels {
            let frame = p.children().find(|n| n.has_tag_name("rect")).unwrap();
            let f = |a: &str| frame.attribute(a).unwrap().parse::<f64>().unwrap();
            let (fx, fy, fw, fh) = (f("x"), f("y"), f("width"), f("height"));
            for t in p.descendants().filter(|n| n.has_tag_name("text")) {
                // Panel text is 11 px or smaller: 6 px per character is its width.
                let b = placed(&t).bounds(6.0 * t.text().unwrap_or_default().chars().count() as f64);
                assert!(
                    b.0 >= fx && b.2 <= fx + fw && b.3 <= fy + fh,
                    "{:?} leaves its panel: {b:?}",
                    t.text()
                );
            }
        }
        // No text collides with another or leaves the picture.
        let (boxes, w, h) = boxes_and_size(&svg);
        for (i, a) in boxes.iter().enumerate() {
            assert!(
                a.0 >= 0.0 && a.2 <= w && a.1 >= 0.0 && a.3 <= h,
                "text {i} clipped: {a:?}"
            );
            for b in &boxes[i + 1..] {
                assert_eq!(overlap(*a, *b), 0.0, "{a:?} and {b:?} collide");
            }
        }
        assert!(budget_chart(&[], "classic").contains("no data"));
        let evil = budget_chart(&[case("<script>", 1, 1.0, 0.0)], "classic");
        assert!(!evil.contains("<script>"));
    }

    #[test]
    fn the_threshold_tag_keeps_off_the_curve() {
        // Peeling: a cut budget saves time, so the curve crosses 1/255 mid-panel. Lists:
        // every budget costs about the exact time, so the curve climbs through 1/255 at
        // 100 %, where the tag used to sit.
        let mut cases = Vec::new();
        for (b, ms, e) in [(1, 10.0, 20.0), (2, 20.0, 3.0), (3, 30.0, 0.5), (6, 60.0, 0.0)] {
            cases.push(case("peeled", b, ms, e));
        }
        for (b, ms, e) in [(1, 6.8, 8.0), (2, 6.9, 2.0), (3, 6.95, 0.6), (6, 7.0, 0.0)] {
            cases.push(case("listed", b, ms, e));
        }
        let svg = budget_chart(&cases, "classic");
        let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
        let mut anchors = Vec::new();
        for panel in doc.descendants().filter(|n| n.attribute("class") == Some("panel")) {
            let curve: Vec<(f64, f64)> = panel
                .descendants()
                .find(|n| n.attribute("class") == Some("series"))
                .unwrap()
                .attribute("points")
                .unwrap()
                .split(' ')
                .map(|xy| {
                    let (x, y) = xy.split_once(',').unwrap();
                    (x.parse().unwrap(), y.parse().unwrap())
                })
                .collect();
            let tag = panel
                .descendants()
                .find(|n| n.attribute("class") == Some("threshold-tag"))
                .unwrap();
            assert_eq!(tag.text(), Some(THRESHOLD_TAG));
            let at = |a: &str| tag.attribute(a).unwrap().parse::<f64>().unwrap();
            let (x, y, w) = (at("x"), at("y"), 6.0 * THRESHOLD_TAG.len() as f64);
            let anchor = tag.attribute("text-anchor").unwrap();
            let (bx0, bx1) = if anchor == "end" { (x - w, x) } else { (x, x + w) };
            assert!(
                !curve_meets_box(&curve, (bx0, y - 9.0, bx1, y + 2.0)),
                "{:?}: the tag at {anchor} lies on the curve {curve:?}",
                panel.attribute("data-scene")
            );
            anchors.push(anchor.to_string());
        }
        // The right end where it is free, the left where the curve takes the right.
        assert_eq!(anchors, ["end", "start"]);
    }

    #[test]
    fn a_curve_meets_a_box_through_a_point_or_a_segment() {
        let b = (10.0, 10.0, 20.0, 20.0);
        assert!(curve_meets_box(&[(15.0, 15.0)], b), "a point inside");
        assert!(curve_meets_box(&[(0.0, 15.0), (30.0, 15.0)], b), "a segment across");
        assert!(
            curve_meets_box(&[(15.0, 0.0), (15.0, 40.0)], b),
            "a vertical segment across"
        );
        assert!(!curve_meets_box(&[(0.0, 0.0), (30.0, 0.0)], b), "a segment above");
        assert!(!curve_meets_box(&[(0.0, 40.0), (5.0, 0.0)], b), "a segment beside");
        assert!(!curve_meets_box(&[], b));
        // A zero-length segment is its point.
        assert!(curve_meets_box(&[(12.0, 12.0), (12.0, 12.0)], b));
    }
}
