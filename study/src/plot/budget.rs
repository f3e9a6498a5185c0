//! The layer-budget chart: error against budget per stimulus, one panel each.

use super::*;

/// Side of one panel of the budget chart, and the panels per row.
pub(crate) const PANEL_W: f64 = 360.0;
pub(crate) const PANEL_H: f64 = 230.0;
pub(crate) const PANELS_PER_ROW: usize = 3;
/// Height of the chart's title and axis legend above the panels.
pub(crate) const HEADER: f64 = 64.0;

/// The tag of a budget panel's threshold line.
pub(crate) const THRESHOLD_TAG: &str = "1/255";

/// Whether the polyline `curve` (its points drawn as dots of radius 2.5) comes within
/// the box (x0, y0, x1, y1): each segment is sampled every pixel or so.
pub(crate) fn curve_meets_box(curve: &[(f64, f64)], (bx0, by0, bx1, by1): (f64, f64, f64, f64)) -> bool {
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
pub(crate) struct BudgetPanel {
    pub(crate) title: String,
    pub(crate) points: Vec<(u32, f64, f64)>,
}

impl BudgetPanel {
    /// The exact render: the largest budget (the scene's depth complexity).
    pub(crate) fn exact(&self) -> Option<(u32, f64, f64)> {
        self.points.last().copied()
    }

    /// The first budget whose mean error is below 1/255 (what the accuracy report's
    /// summary calls the smallest sufficient budget; the exact render at worst).
    pub(crate) fn sufficient(&self) -> Option<(u32, f64, f64)> {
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
        no_data(&mut out, w / 2.0, h / 2.0);
    }
    for (i, p) in panels.iter().enumerate() {
        let ox = (i % PANELS_PER_ROW) as f64 * PANEL_W;
        let oy = HEADER + (i / PANELS_PER_ROW) as f64 * PANEL_H;
        budget_panel(&mut out, p, ox, oy);
    }
    out.push_str("</svg>");
    out
}

pub(crate) fn budget_panel(out: &mut String, p: &BudgetPanel, ox: f64, oy: f64) {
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
