//! Charts as SVG text, drawn on the server so that they read without JavaScript (the
//! dashboard inlines them; `…/plots/{part}/{variable}.svg` serves them alone): an
//! estimate with its interval per method (thesis figs. 5.6–5.10), and accuracy against
//! completion time per method, both with their intervals. Every label is escaped.
//!
//! How the value axes run ([`ValueAxis`]; docs/study-server.md, "Charts"):
//! - completion times on a **logarithmic** axis: they are positive and skewed, and their
//!   intervals are ratios (a geometric mean × or ÷ a factor); on a linear axis one
//!   method's long interval had crushed every other point against the left edge;
//! - error rates over the whole of [0, 1], as before;
//! - angles linearly, following the data but never beyond the variable's range
//!   ([`crate::analysis::domain`]: [0, 180]° for the angular error, [−90, 90]° for the
//!   signed slant error, …); an interval chart includes 0;
//! - **no single interval stretches an axis**: an axis shows every estimate, and each
//!   interval only as far as [`REACH`] typical interval reaches (or half the span of the
//!   estimates, if that is more) beyond them. An interval that runs on is drawn to the
//!   edge with an arrowhead, and the interval chart writes its end beside the arrow; a
//!   note under the chart says so. The exact ends are in the tables beside every chart.

use diaphane_renderer::accuracy::AccuracyCase;
use std::fmt::Write;

use crate::analysis::{self, Scale, Variable};

mod budget;
mod tradeoff;

pub use budget::*;
pub use tradeoff::*;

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

/// A round number as a tick of a log axis shows it: no trailing zeros, no rounding noise
/// (0.30000000000000004 is "0.3").
fn number_label(x: f64) -> String {
    let s = format!("{x:.6}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

/// An interval's end written beside the arrow that stands for it: three figures or so.
fn end_label(x: f64) -> String {
    if x.abs() >= 1e7 || (x != 0.0 && x.abs() < 1e-3) {
        format!("{x:.1e}")
    } else if x.abs() >= 100.0 {
        format!("{x:.0}")
    } else if x.abs() >= 1.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.3}")
    }
}

/// How a chart's value axis runs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ValueAxis {
    /// Always the whole of [lo, hi] (error rates: 0 to 1).
    Whole { lo: f64, hi: f64 },
    /// Linear, following the data, never beyond [lo, hi] (the variable's range).
    Linear { lo: f64, hi: f64 },
    /// Logarithmic, following the data (positive values: completion times).
    Log,
}

impl ValueAxis {
    /// The axis of a variable's values: log for times, all of [0, 1] for rates, linear
    /// within the variable's range for angles.
    pub fn of(v: &Variable) -> ValueAxis {
        match v.scale {
            Scale::Rate => ValueAxis::Whole { lo: 0.0, hi: 1.0 },
            Scale::LogMean => ValueAxis::Log,
            Scale::Mean => {
                let (lo, hi) = analysis::domain(v.var);
                ValueAxis::Linear { lo, hi }
            }
        }
    }
}

/// An interval may reach this many typical reaches (the geometric median of every
/// interval end's distance from its estimate) beyond the estimates before the axis stops
/// following it.
pub const REACH: f64 = 3.0;

/// …or this share of the estimates' own span, where that is more (an axis whose
/// estimates lie far apart has room for intervals of that size anyway).
const SPAN_SHARE: f64 = 0.5;

/// An end this share of the axis or less past it is shown whole after all: clipping is
/// for an interval that would stretch the axis, not one that would add a tick.
const LITTLE_PAST: f64 = 1.0 / 3.0;

/// One estimate with its interval, as an axis sees it.
#[derive(Clone, Copy, Debug)]
struct Span {
    estimate: f64,
    low: Option<f64>,
    high: Option<f64>,
}

fn spans_of<'a>(bars: impl Iterator<Item = &'a Bar>) -> Vec<Span> {
    bars.filter_map(|b| {
        b.estimate.filter(|e| e.is_finite()).map(|estimate| Span {
            estimate,
            low: b.low.filter(|x| x.is_finite()),
            high: b.high.filter(|x| x.is_finite()),
        })
    })
    .collect()
}

/// The geometric median of the positive values (0 where there are none).
fn geometric_median(xs: &[f64]) -> f64 {
    let mut logs: Vec<f64> = xs
        .iter()
        .filter(|x| **x > 0.0 && x.is_finite())
        .map(|x| x.ln())
        .collect();
    if logs.is_empty() {
        return 0.0;
    }
    logs.sort_by(f64::total_cmp);
    let n = logs.len();
    let m = if n % 2 == 1 {
        logs[n / 2]
    } else {
        (logs[n / 2 - 1] + logs[n / 2]) / 2.0
    };
    m.exp()
}

/// The range an axis must show, in its own coordinate `t(value)` (the value, or its
/// log): every estimate (and `anchor`, such as 0), and each interval end as far as
/// [`REACH`] typical reaches or [`SPAN_SHARE`] of that core beyond it. `None` without
/// an estimate.
fn shown_range(spans: &[Span], t: impl Fn(f64) -> f64, anchor: Option<f64>) -> Option<(f64, f64)> {
    let mut core: Option<(f64, f64)> = None;
    let mut reaches = Vec::new();
    let mut ends = Vec::new();
    for s in spans {
        let e = t(s.estimate);
        if !e.is_finite() {
            continue;
        }
        core = Some(core.map_or((e, e), |(a, b)| (a.min(e), b.max(e))));
        for end in [s.low, s.high].into_iter().flatten() {
            let x = t(end);
            if x.is_finite() {
                reaches.push((x - e).abs());
                ends.push(x);
            }
        }
    }
    let (mut lo, mut hi) = core?;
    if let Some(z) = anchor.filter(|z| z.is_finite()) {
        lo = lo.min(z);
        hi = hi.max(z);
    }
    let room = (REACH * geometric_median(&reaches)).max(SPAN_SHARE * (hi - lo));
    let (core_lo, core_hi) = (lo, hi);
    for &x in &ends {
        lo = lo.min(x.max(core_lo - room));
        hi = hi.max(x.min(core_hi + room));
    }
    let (mut whole_lo, mut whole_hi) = (lo, hi);
    let little = LITTLE_PAST * (hi - lo);
    for &x in &ends {
        if x < lo && lo - x <= little {
            whole_lo = whole_lo.min(x);
        }
        if x > hi && x - hi <= little {
            whole_hi = whole_hi.max(x);
        }
    }
    Some((whole_lo, whole_hi))
}

/// An axis: its range, whether it is logarithmic, its ticks and their labels.
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
    ticks: Vec<f64>,
    labels: Vec<String>,
}

/// Smallest ratio a log axis spans (a lone estimate without an interval: ±22 %).
const LEAST_LOG_SPAN: f64 = 1.5;

impl Axis {
    /// A linear axis from the values' range, 0 included where asked, all of [0, 1] for
    /// `clamp01` (the budget chart's).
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
        Axis::linear(lo, hi, None)
    }

    /// The axis of `spans` drawn as `kind` over `px` pixels (`horizontal`: tick labels
    /// side by side); `zero`: a linear axis includes 0 where its range does.
    fn fit(spans: &[Span], kind: ValueAxis, zero: bool, px: f64, horizontal: bool) -> Axis {
        match kind {
            ValueAxis::Whole { lo, hi } => Axis::linear(lo, hi, Some((lo, hi))),
            ValueAxis::Linear { lo: dlo, hi: dhi } => {
                let anchor = (zero && dlo <= 0.0 && 0.0 <= dhi).then_some(0.0);
                let (mut lo, mut hi) = shown_range(spans, |x| x, anchor).unwrap_or((0.0, 1.0));
                lo = lo.max(dlo);
                hi = hi.min(dhi);
                if !(hi - lo >= 1e-12) {
                    // Every value the same (at a bound, perhaps): a unit around it, inside
                    // the range.
                    let c = (lo + hi) / 2.0;
                    (lo, hi) = (c - 0.5, c + 0.5);
                    if lo < dlo {
                        (lo, hi) = (dlo, (dlo + 1.0).min(dhi));
                    }
                    if hi > dhi {
                        (lo, hi) = ((dhi - 1.0).max(dlo), dhi);
                    }
                }
                Axis::linear(lo, hi, Some((dlo, dhi)))
            }
            ValueAxis::Log => {
                let (mut a, mut b) = shown_range(spans, |x| if x > 0.0 { x.ln() } else { f64::NAN }, None)
                    .unwrap_or((1000f64.ln(), 10000f64.ln()));
                let least = LEAST_LOG_SPAN.ln();
                if b - a < least {
                    let c = (a + b) / 2.0;
                    (a, b) = (c - least / 2.0, c + least / 2.0);
                }
                let pad = 0.06 * (b - a);
                Axis::logarithmic((a - pad).exp(), (b + pad).exp(), px, horizontal)
            }
        }
    }

    /// A linear axis from the round ticks around [lo, hi], cut to `range`.
    fn linear(lo: f64, hi: f64, range: Option<(f64, f64)>) -> Axis {
        let all = ticks(lo, hi);
        let (mut a, mut b) = (*all.first().unwrap_or(&lo), *all.last().unwrap_or(&hi));
        if let Some((dlo, dhi)) = range {
            a = a.max(dlo);
            b = b.min(dhi);
        }
        if !(b > a) {
            (a, b) = (lo, hi.max(lo + 1.0));
        }
        let slack = 1e-9 * (b - a);
        let ticks: Vec<f64> = all.into_iter().filter(|t| *t >= a - slack && *t <= b + slack).collect();
        let step = if ticks.len() >= 2 { ticks[1] - ticks[0] } else { 1.0 };
        Axis {
            lo: a,
            hi: b,
            log: false,
            labels: ticks.iter().map(|t| tick_label(*t, step)).collect(),
            ticks,
        }
    }

    /// A log axis over [lo, hi] (both > 0): ticks at 1, 2, 5 × 10^k or a finer or coarser
    /// set, the finest whose labels keep apart over `px` pixels; round linear ticks where
    /// the range is too narrow for three of them.
    fn logarithmic(lo: f64, hi: f64, px: f64, horizontal: bool) -> Axis {
        let sets: [&[f64]; 5] = [
            &[1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0],
            &[1.0, 1.5, 2.0, 3.0, 5.0, 7.0],
            &[1.0, 2.0, 5.0],
            &[1.0, 3.0],
            &[1.0],
        ];
        let per_px = (hi / lo).ln() / px.max(1.0);
        let (first, last) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
        let apart = |t: &[f64]| {
            let labels: Vec<String> = t.iter().map(|x| number_label(*x)).collect();
            let need = if horizontal {
                labels.iter().map(|l| text_width(l)).fold(0.0, f64::max) + 10.0
            } else {
                LABEL_HEIGHT + 9.0
            };
            t.windows(2).all(|w| (w[1] / w[0]).ln() / per_px >= need)
        };
        let mut chosen: Option<Vec<f64>> = None;
        for (i, set) in sets.iter().enumerate() {
            let t: Vec<f64> = (first..=last)
                .flat_map(|k| set.iter().map(move |m| m * 10f64.powi(k)))
                .filter(|x| *x >= lo && *x <= hi)
                .collect();
            if i == 0 && t.len() < 3 {
                // Narrower than these sets can mark: round steps, placed by their logs.
                let lin: Vec<f64> = ticks(lo, hi).into_iter().filter(|x| *x >= lo && *x <= hi).collect();
                if lin.len() >= 2 {
                    chosen = Some(lin);
                    break;
                }
            }
            if t.len() >= 2 && apart(&t) {
                chosen = Some(t);
                break;
            }
        }
        // Wider than even powers of ten allow (not for times): every few decades.
        let ticks = chosen.unwrap_or_else(|| {
            let decades: Vec<f64> = (first..=last)
                .map(|k| 10f64.powi(k))
                .filter(|x| *x >= lo && *x <= hi)
                .collect();
            let every = (decades.len() / 5).max(1);
            decades.into_iter().step_by(every).collect()
        });
        Axis {
            lo,
            hi,
            log: true,
            labels: ticks.iter().map(|t| number_label(*t)).collect(),
            ticks,
        }
    }

    /// Where `v` lies along the axis: 0 at `lo`, 1 at `hi` (−∞ for v ≤ 0 on a log axis).
    fn position(&self, v: f64) -> f64 {
        if self.log {
            if v > 0.0 {
                (v / self.lo).ln() / (self.hi / self.lo).ln()
            } else {
                f64::NEG_INFINITY
            }
        } else {
            (v - self.lo) / (self.hi - self.lo)
        }
    }

    /// Maps a value to [a, b] (a at lo); values beyond the axis to its nearer end.
    fn map(&self, v: f64, a: f64, b: f64) -> f64 {
        a + self.position(v).clamp(0.0, 1.0) * (b - a)
    }

    /// Whether `v` lies below the axis's start or beyond its end (by more than rounding).
    fn below(&self, v: f64) -> bool {
        self.position(v) < -1e-9
    }

    fn above(&self, v: f64) -> bool {
        self.position(v) > 1.0 + 1e-9
    }

    fn step(&self) -> f64 {
        if self.ticks.len() >= 2 {
            self.ticks[1] - self.ticks[0]
        } else {
            1.0
        }
    }

    /// An axis label that says when the axis is logarithmic.
    fn label(&self, label: &str) -> String {
        if self.log {
            format!("{label} · log scale")
        } else {
            label.to_string()
        }
    }
}

const W: f64 = 640.0;
const H: f64 = 360.0;
const LEFT: f64 = 76.0;
const RIGHT: f64 = 20.0;
/// The top of the plot area under a one-line title (each further line adds
/// [`TITLE_LINE`]).
const TOP: f64 = 40.0;
const BOTTOM: f64 = 76.0;
const TITLE_LINE: f64 = 17.0;
/// Characters of a title line (14 px bold averages about 8 px a character).
const TITLE_CHARS: usize = 74;

/// A title in lines of at most [`TITLE_CHARS`] characters: in two before one of its
/// parentheses where both fit, the longer as short as can be (what is plotted above,
/// the confidence and unit below), else broken between words.
fn title_lines(title: &str) -> Vec<String> {
    let chars = |s: &str| s.chars().count();
    if chars(title) <= TITLE_CHARS {
        return vec![title.to_string()];
    }
    if let Some(at) = title
        .match_indices(" (")
        .map(|(i, _)| i)
        .filter(|&i| i > 0 && chars(&title[..i]) <= TITLE_CHARS && chars(&title[i + 1..]) <= TITLE_CHARS)
        .min_by_key(|&i| chars(&title[..i]).max(chars(&title[i + 1..])))
    {
        return vec![title[..at].to_string(), title[at + 1..].to_string()];
    }
    let mut lines: Vec<String> = Vec::new();
    let mut line = String::new();
    for word in title.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > TITLE_CHARS {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    lines.push(line);
    lines
}

/// Opens the SVG with its title; returns the top of the plot area below the title.
fn open_svg(out: &mut String, title: &str) -> f64 {
    let _ = write!(
        out,
        r#"<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" height="{H}" role="img" aria-label="{t}" font-family="sans-serif" font-size="12"><title>{t}</title><rect width="{W}" height="{H}" fill="white"/>"#,
        t = escape(title),
    );
    let lines = title_lines(title);
    for (i, l) in lines.iter().enumerate() {
        let _ = write!(
            out,
            r#"<text class="title" x="{x}" y="{y}" text-anchor="middle" font-size="14" font-weight="bold">{l}</text>"#,
            x = W / 2.0,
            y = 22.0 + TITLE_LINE * i as f64,
            l = escape(l)
        );
    }
    TOP + TITLE_LINE * (lines.len() - 1) as f64
}

fn y_axis(out: &mut String, axis: &Axis, label: &str, top: f64) {
    let (y0, y1) = (H - BOTTOM, top);
    for (t, l) in axis.ticks.iter().zip(&axis.labels) {
        let y = axis.map(*t, y0, y1);
        let _ = write!(
            out,
            r##"<line x1="{LEFT}" x2="{x2}" y1="{y:.2}" y2="{y:.2}" stroke="#ddd"/><text class="tick" x="{tx}" y="{ty:.2}" text-anchor="end">{l}</text>"##,
            x2 = W - RIGHT,
            tx = LEFT - 6.0,
            ty = y + 4.0,
            l = escape(l)
        );
    }
    let _ = write!(
        out,
        r##"<line x1="{LEFT}" x2="{LEFT}" y1="{y0}" y2="{y1}" stroke="#333"/><text class="axis-label" transform="translate(18 {cy}) rotate(-90)" text-anchor="middle">{l}</text>"##,
        cy = (y0 + y1) / 2.0,
        l = escape(&axis.label(label))
    );
}

/// An x axis along the bottom, with light grid lines, tick labels and its label.
fn x_axis(out: &mut String, axis: &Axis, label: &str, top: f64) {
    let (x0, x1, y0, y1) = (LEFT, W - RIGHT, H - BOTTOM, top);
    for (t, l) in axis.ticks.iter().zip(&axis.labels) {
        let x = axis.map(*t, x0, x1);
        let _ = write!(
            out,
            r##"<line x1="{x:.2}" x2="{x:.2}" y1="{y0}" y2="{y1}" stroke="#eee"/><text class="tick" x="{x:.2}" y="{ty}" text-anchor="middle">{l}</text>"##,
            ty = y0 + 16.0,
            l = escape(l)
        );
    }
    let _ = write!(
        out,
        r##"<line x1="{x0}" x2="{x1}" y1="{y0}" y2="{y0}" stroke="#333"/><text class="axis-label" x="{cx}" y="{ty}" text-anchor="middle">{l}</text>"##,
        cx = (x0 + x1) / 2.0,
        ty = y0 + 40.0,
        l = escape(&axis.label(label))
    );
}

/// "no data", greyed, centred on (x, y): where a chart or one of its bars has nothing
/// to show.
fn no_data(out: &mut String, x: f64, y: f64) {
    let _ = write!(
        out,
        r##"<text x="{x:.2}" y="{y:.2}" text-anchor="middle" fill="#999">no data</text>"##
    );
}

/// The note under a chart with an interval that runs past its axis.
fn clipped_note(out: &mut String, text: &str) {
    let _ = write!(
        out,
        r##"<text class="clipped-note" x="{LEFT}" y="{y}" font-size="11" fill="#555">{t}</text>"##,
        y = H - 8.0,
        t = escape(text)
    );
}

/// An arrowhead at (x, y) pointing `dir` (up, down, left, right): an interval that runs
/// on past the axis.
fn arrowhead(out: &mut String, x: f64, y: f64, dir: char, colour: &str) {
    let (a, b) = match dir {
        '^' => ((x - 5.0, y + 8.0), (x + 5.0, y + 8.0)),
        'v' => ((x - 5.0, y - 8.0), (x + 5.0, y - 8.0)),
        '<' => ((x + 8.0, y - 5.0), (x + 8.0, y + 5.0)),
        _ => ((x - 8.0, y - 5.0), (x - 8.0, y + 5.0)),
    };
    let _ = write!(
        out,
        r#"<polygon class="arrow" points="{x:.2},{y:.2} {:.2},{:.2} {:.2},{:.2}" fill="{colour}" stroke="none"/>"#,
        a.0, a.1, b.0, b.1
    );
}

/// Which ends of an interval run past the axis: `data-clipped`'s value, if any.
fn clipped_attr(low: bool, high: bool) -> &'static str {
    match (low, high) {
        (true, true) => r#" data-clipped="both""#,
        (true, false) => r#" data-clipped="low""#,
        (false, true) => r#" data-clipped="high""#,
        (false, false) => "",
    }
}

/// Series colours, told apart also in greyscale by their labels.
const COLOURS: [&str; 8] = [
    "#1f5fa8", "#c4411c", "#2e8b3e", "#7a3fa0", "#b8860b", "#444", "#0a8a8a", "#b03060",
];

/// The estimate and its interval per category (method), with n under each; the value
/// axis runs as `axis` says (with 0 on a linear one).
pub fn interval_chart(title: &str, y_label: &str, bars: &[Bar], axis: ValueAxis) -> String {
    let mut out = String::new();
    let top = open_svg(&mut out, title);
    let (y0, y1) = (H - BOTTOM, top);
    let axis = Axis::fit(&spans_of(bars.iter()), axis, true, y0 - y1, false);
    y_axis(&mut out, &axis, y_label, top);
    let _ = write!(
        out,
        r##"<line x1="{LEFT}" x2="{x2}" y1="{y0}" y2="{y0}" stroke="#333"/>"##,
        x2 = W - RIGHT
    );
    let slot = (W - LEFT - RIGHT) / bars.len().max(1) as f64;
    let mut clipped = false;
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
        match b.estimate.filter(|e| e.is_finite()) {
            None => no_data(&mut out, x, (y0 + y1) / 2.0),
            Some(e) => {
                let ye = axis.map(e, y0, y1);
                if let (Some(lo), Some(hi)) = (b.low.filter(|v| v.is_finite()), b.high.filter(|v| v.is_finite())) {
                    let (cut_lo, cut_hi) = (axis.below(lo), axis.above(hi));
                    clipped |= cut_lo || cut_hi;
                    let (ylo, yhi) = (axis.map(lo, y0, y1), axis.map(hi, y0, y1));
                    let _ = write!(
                        out,
                        r##"<g class="ci" data-label="{l}" data-low="{lo}" data-high="{hi}"{c} stroke="#1f5fa8" stroke-width="2"><line x1="{x:.2}" x2="{x:.2}" y1="{ylo:.2}" y2="{yhi:.2}"/>"##,
                        l = escape(&b.label),
                        c = clipped_attr(cut_lo, cut_hi),
                    );
                    for (y, cut, dir) in [(ylo, cut_lo, 'v'), (yhi, cut_hi, '^')] {
                        if cut {
                            arrowhead(&mut out, x, y, dir, "#1f5fa8");
                        } else {
                            let _ = write!(
                                out,
                                r#"<line x1="{a:.2}" x2="{c:.2}" y1="{y:.2}" y2="{y:.2}"/>"#,
                                a = x - 8.0,
                                c = x + 8.0
                            );
                        }
                    }
                    out.push_str("</g>");
                    for (v, y, cut) in [(lo, ylo - 3.0, cut_lo), (hi, yhi + 11.0, cut_hi)] {
                        if cut {
                            // Right of the whisker, or left of it where the chart ends.
                            let text = format!("to {}", end_label(v));
                            let (tx, anchor) = if x + 9.0 + text_width(&text) <= W - 2.0 {
                                (x + 9.0, "start")
                            } else {
                                (x - 9.0, "end")
                            };
                            let _ = write!(
                                out,
                                r##"<text class="clipped-value" x="{tx:.2}" y="{y:.2}" text-anchor="{anchor}" font-size="11" fill="#1f5fa8">{t}</text>"##,
                                t = escape(&text)
                            );
                        }
                    }
                }
                let _ = write!(
                    out,
                    r##"<circle class="estimate" data-label="{l}" data-value="{e}" cx="{x:.2}" cy="{ye:.2}" r="5" fill="#1f5fa8"/>"##,
                    l = escape(&b.label)
                );
            }
        }
    }
    if clipped {
        clipped_note(
            &mut out,
            "An arrow: the interval runs on past the axis, to the value beside it (the table has it too).",
        );
    }
    out.push_str("</svg>");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    const ANGLE: ValueAxis = ValueAxis::Linear { lo: 0.0, hi: 180.0 };
    const RATE: ValueAxis = ValueAxis::Whole { lo: 0.0, hi: 1.0 };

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
            ANGLE,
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
            RATE,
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
            ValueAxis::Log,
            RATE,
        );
        assert!(!t.contains("<script>"));
        let doc = roxmltree::Document::parse(&t).expect("well-formed SVG");
        assert_eq!(
            doc.descendants()
                .filter(|n| n.attribute("class") == Some("method"))
                .count(),
            1
        );
        assert!(tradeoff_chart("x", "y", "z", &[], ValueAxis::Log, ANGLE).contains("no data"));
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
        let svg = tradeoff_chart("Shape", "time (ms)", "angle error (°)", &points, ValueAxis::Log, ANGLE);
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

    /// The `ci` groups of a chart, each with its whisker's pixel ends (low, high).
    fn whiskers(svg: &str) -> Vec<(String, f64, f64, Option<String>)> {
        let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
        doc.descendants()
            .filter(|n| n.attribute("class") == Some("ci"))
            .map(|g| {
                let l = g.children().find(|c| c.is_element()).unwrap();
                (
                    g.attribute("data-label").unwrap().to_string(),
                    l.attribute("y1").unwrap().parse().unwrap(),
                    l.attribute("y2").unwrap().parse().unwrap(),
                    g.attribute("data-clipped").map(str::to_string),
                )
            })
            .collect()
    }

    /// The tick labels of a chart's vertical axis, as numbers, with their y.
    fn y_ticks(svg: &str) -> Vec<(f64, f64)> {
        let doc = roxmltree::Document::parse(svg).expect("well-formed SVG");
        doc.descendants()
            .filter(|n| n.attribute("class") == Some("tick") && n.attribute("text-anchor") == Some("end"))
            .map(|n| {
                (
                    n.text().unwrap().parse().unwrap(),
                    n.attribute("y").unwrap().parse::<f64>().unwrap(),
                )
            })
            .collect()
    }

    #[test]
    fn times_run_on_a_log_axis() {
        let svg = interval_chart(
            "shape: completion time",
            "completion time (ms, geometric mean)",
            &[bar("a", 8, 2000.0, 1000.0, 4000.0), bar("b", 8, 4000.0, 2000.0, 8000.0)],
            ValueAxis::Log,
        );
        let w = whiskers(&svg);
        // Each interval is × or ÷ 2: on a log axis both span the same pixels, and b's
        // low end sits where a's estimate does.
        let (a, b) = ((w[0].1 - w[0].2), (w[1].1 - w[1].2));
        assert!((a - b).abs() < 0.02, "{a} {b}");
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let cy = doc
            .descendants()
            .find(|n| n.attribute("class") == Some("estimate"))
            .unwrap()
            .attribute("cy")
            .unwrap()
            .parse::<f64>()
            .unwrap();
        assert!((cy - w[1].1).abs() < 0.02);
        assert!(svg.contains("· log scale"));
        // Ticks are round and rise with equal ratios equally.
        let t = y_ticks(&svg);
        assert!(t.len() >= 3, "{t:?}");
        assert!(t.iter().all(|(v, _)| *v >= 800.0 && *v <= 10_000.0), "{t:?}");
    }

    #[test]
    fn one_long_interval_does_not_stretch_the_axis() {
        // The text part's times: three methods near 3 s, one of two participants whose
        // log-t interval runs from 0.8 to 50 s (the axis ran to 50,000 ms).
        let bars = [
            bar("classic", 8, 3000.0, 2600.0, 3500.0),
            bar("ghosting", 8, 3300.0, 2900.0, 3800.0),
            bar("labels-over", 2, 6300.0, 800.0, 50_000.0),
            bar("opaque", 8, 2800.0, 2400.0, 3300.0),
        ];
        let svg = interval_chart("text: completion time", "completion time (ms)", &bars, ValueAxis::Log);
        let w = whiskers(&svg);
        assert_eq!(w[2].3.as_deref(), Some("both"), "{w:?}");
        assert!(w.iter().enumerate().all(|(i, x)| i == 2 || x.3.is_none()));
        let t = y_ticks(&svg);
        let top = t.iter().map(|x| x.0).fold(0.0, f64::max);
        assert!((5000.0..50_000.0).contains(&top), "{t:?}");
        // The others are readable: each interval spans a good part of the plot's height.
        for (i, x) in w.iter().enumerate() {
            if i != 2 {
                assert!(x.1 - x.2 > 20.0, "{x:?}");
            }
        }
        assert!(
            svg.contains("to 50000") && svg.contains("to 800"),
            "the ends are written"
        );
        assert!(svg.contains("clipped-note"));
        // The trade-off chart of the same part: the time axis does not run to 50 s
        // either, and the clipped whisker carries its arrows.
        let points: Vec<TradeoffPoint> = bars
            .iter()
            .map(|b| TradeoffPoint {
                label: b.label.clone(),
                time: b.clone(),
                accuracy: bar("e", b.n, 0.1, 0.02, 0.3),
            })
            .collect();
        let svg = tradeoff_chart("text", "time (ms)", "text error rate", &points, ValueAxis::Log, RATE);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let xs: Vec<f64> = doc
            .descendants()
            .filter(|n| n.attribute("class") == Some("tick") && n.attribute("text-anchor") == Some("middle"))
            .map(|n| n.text().unwrap().parse().unwrap())
            .collect();
        assert!(xs.iter().all(|x| *x < 50_000.0), "{xs:?}");
        let clipped: Vec<_> = doc
            .descendants()
            .filter(|n| n.attribute("data-time-clipped").is_some())
            .map(|n| n.attribute("data-label").unwrap())
            .collect();
        assert_eq!(clipped, ["labels-over"]);
        // The three close methods are spread over more than a fifth of the width.
        let cx: Vec<f64> = doc
            .descendants()
            .filter(|n| n.has_tag_name("circle"))
            .map(|n| n.attribute("cx").unwrap().parse().unwrap())
            .collect();
        let (a, b) = (
            cx.iter().copied().fold(f64::INFINITY, f64::min),
            cx.iter().copied().fold(0.0, f64::max),
        );
        assert!(b - a > (W - LEFT - RIGHT) / 5.0, "{cx:?}");
        assert_labels_clear(&svg, 4);
    }

    #[test]
    fn angle_axes_stay_in_the_angles_range() {
        // An angular error near 0 with a wide interval (cut to 0 by the analysis) and
        // one far wider: the axis starts at 0, never below, and stops well before 180.
        let bars = [
            bar("classic", 8, 22.0, 18.0, 26.0),
            bar("ghosting", 8, 25.0, 20.0, 30.0),
            bar("opaque", 2, 9.0, 0.0, 120.0),
        ];
        let svg = interval_chart("shape: angular error", "angular error (°)", &bars, ANGLE);
        let t = y_ticks(&svg);
        assert_eq!(t[0].0, 0.0, "{t:?}");
        assert!(t.iter().all(|x| x.0 >= 0.0 && x.0 <= 80.0), "{t:?}");
        let w = whiskers(&svg);
        assert_eq!(w[2].3.as_deref(), Some("high"));
        assert!(svg.contains("to 120"));
        // The bottom of the cut interval is the axis's 0, drawn with its cap.
        assert!((w[2].1 - (H - BOTTOM)).abs() < 0.01);
        // A signed slant error near −90°: the axis stops at the range's end.
        let slant = ValueAxis::Linear { lo: -90.0, hi: 90.0 };
        let svg = interval_chart(
            "slant",
            "slant error (°)",
            &[bar("a", 3, -80.0, -90.0, -70.0), bar("b", 3, -85.0, -90.0, -75.0)],
            slant,
        );
        let t = y_ticks(&svg);
        assert!(t.iter().all(|x| x.0 >= -90.0 && x.0 <= 90.0), "{t:?}");
        assert!(whiskers(&svg).iter().all(|w| w.3.is_none()));
        // Every estimate at the range's end, no interval: a valid axis, inside the range.
        for (axis, v) in [(ANGLE, 180.0), (ANGLE, 0.0), (RATE, 1.0), (ValueAxis::Log, 50.0)] {
            let svg = interval_chart(
                "edge",
                "y",
                &[
                    Bar {
                        label: "a".into(),
                        n: 1,
                        estimate: Some(v),
                        low: None,
                        high: None,
                    },
                    bar("b", 3, v, v, v),
                ],
                axis,
            );
            assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
            let t = y_ticks(&svg);
            assert!(t.len() >= 2, "{axis:?} {v}: {t:?}");
            if let ValueAxis::Linear { lo, hi } = axis {
                assert!(t.iter().all(|x| x.0 >= lo && x.0 <= hi), "{t:?}");
            }
        }
    }

    #[test]
    fn values_that_are_not_numbers_are_no_data() {
        let svg = interval_chart(
            "x",
            "y",
            &[
                Bar {
                    label: "nan".into(),
                    n: 3,
                    estimate: Some(f64::NAN),
                    low: Some(f64::NEG_INFINITY),
                    high: Some(f64::INFINITY),
                },
                bar("one", 3, 2.0, 1.0, 3.0),
            ],
            ANGLE,
        );
        assert!(!svg.contains("NaN") && !svg.contains("inf"), "{svg}");
        assert!(svg.contains("no data"));
        let t = tradeoff_chart(
            "x",
            "t",
            "a",
            &[TradeoffPoint {
                label: "p".into(),
                time: bar("t", 3, 1000.0, f64::NAN, 1200.0),
                accuracy: bar("a", 3, 20.0, 10.0, f64::INFINITY),
            }],
            ValueAxis::Log,
            ANGLE,
        );
        assert!(!t.contains("NaN") && !t.contains("inf"), "{t}");
    }

    #[test]
    fn log_ticks_are_round_and_apart() {
        for (lo, hi) in [
            (900.0, 1500.0),
            (1000.0, 1300.0),
            (300.0, 60_000.0),
            (50.0, 1_800_000.0),
            (2.0, 3.0),
        ] {
            for horizontal in [true, false] {
                let a = Axis::logarithmic(lo, hi, 544.0, horizontal);
                assert!(a.ticks.len() >= 2, "{lo}–{hi}: {:?}", a.ticks);
                assert!(a.ticks.iter().all(|t| *t >= lo && *t <= hi), "{:?}", a.ticks);
                assert!(a.ticks.windows(2).all(|w| w[0] < w[1]));
                for l in &a.labels {
                    assert!(l.len() <= 7 && !l.contains('e'), "{l}");
                }
                if horizontal {
                    let px: Vec<f64> = a.ticks.iter().map(|t| a.map(*t, 0.0, 544.0)).collect();
                    let widest = a.labels.iter().map(|l| text_width(l)).fold(0.0, f64::max);
                    assert!(px.windows(2).all(|w| w[1] - w[0] >= widest), "{px:?} {:?}", a.labels);
                }
            }
        }
        assert_eq!(number_label(0.30000000000000004), "0.3");
        assert_eq!(number_label(1500.0000000000002), "1500");
    }

    #[test]
    fn long_titles_wrap_and_stay_whole_in_the_title_element() {
        let title = "shape: completion time (ms, geometric mean) (95 % CI, participant-level (n = participants))";
        let svg = interval_chart(title, "y", &[bar("a", 3, 1000.0, 900.0, 1100.0)], ValueAxis::Log);
        let doc = roxmltree::Document::parse(&svg).unwrap();
        let lines: Vec<&str> = doc
            .descendants()
            .filter(|n| n.attribute("class") == Some("title"))
            .map(|n| n.text().unwrap())
            .collect();
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(lines.iter().all(|l| l.chars().count() <= TITLE_CHARS));
        assert_eq!(lines.join(" "), title);
        assert!(svg.contains(&format!("<title>{}</title>", escape(title))));
    }
}
