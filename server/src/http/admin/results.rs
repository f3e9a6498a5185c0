//! A study's results: the statistics of [`crate::analysis`] as tables and SVG charts
//! (accuracy and completion time side by side) and the same numbers as JSON (the CSV
//! downloads are [`super::downloads`]). The page opens with a contents bar (a link per part and per
//! variable to its section's `id`: no JavaScript), and says what the report left out.
//! Each chart's value axis is [`ValueAxis::of`] its variable: times on a log axis,
//! rates over [0, 1], angles within their range.

use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::extract::{Path, Query, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html};
use crate::http::{ApiError, AppState};
use crate::store::{CachedReport, Experimenter, Study};
use diaphane_study::analysis::{self, MixedRow, Options, Report, Scale, Summary, Unit, VARIABLES};
use diaphane_study::plot::{self, Bar, TradeoffPoint, ValueAxis};
use diaphane_study::stats::RateInterval;

/// The dashboard's choices (a GET form: bookmarkable, no CSRF needed).
#[derive(Clone, Debug, Deserialize)]
pub struct ResultsQuery {
    confidence: Option<String>,
    rate: Option<String>,
    by_model: Option<String>,
    /// `participant` (the default) or `trial`.
    unit: Option<String>,
    /// Planner half-widths: degrees, a proportion, a relative width for times.
    hw_deg: Option<f64>,
    hw_rate: Option<f64>,
    hw_time: Option<f64>,
}

impl ResultsQuery {
    fn options(&self) -> Result<Options, HtmlError> {
        let confidence = match self.confidence.as_deref().unwrap_or("0.95") {
            "0.90" | "0.9" => 0.90,
            "0.95" => 0.95,
            "0.99" => 0.99,
            other => {
                return Err(HtmlError(ApiError::Invalid(format!(
                    "the confidence level is 0.90, 0.95 or 0.99, not {other:?}"
                ))));
            }
        };
        let rate_interval = match self.rate.as_deref().unwrap_or("adjusted-wald") {
            "adjusted-wald" => RateInterval::AdjustedWald,
            "wilson" => RateInterval::Wilson,
            "clopper-pearson" => RateInterval::ClopperPearson,
            other => {
                return Err(HtmlError(ApiError::Invalid(format!(
                    "the rate interval is adjusted-wald, wilson or clopper-pearson, not {other:?}"
                ))));
            }
        };
        let unit = match self.unit.as_deref() {
            None | Some("") => Unit::Participant,
            Some(u) => Unit::parse(u).ok_or_else(|| {
                HtmlError(ApiError::Invalid(format!(
                    "the unit is participant or trial, not {u:?}"
                )))
            })?,
        };
        Ok(Options {
            confidence,
            rate_interval,
            by_model: self.by_model.as_deref().is_some_and(|v| v == "1" || v == "on"),
            unit,
        })
    }
}

/// The report of the study's stored trials (practice and excluded left out), from the
/// store's results cache: what changed since the last visit is read, not the study
/// (`store/analysis_cache.rs`); the mixed models are the last fit's.
async fn report(state: &AppState, study: &Study, options: &Options) -> Result<CachedReport, HtmlError> {
    state
        .store
        .cached_report(study, options)
        .await
        .map_err(|e| HtmlError(ApiError::Internal(e.to_string())))
}

/// The number as the page shows it (the exact value is in the cell's `data-value`);
/// "–" for none (the report has no NaN, and the page shows none either).
fn show(x: Option<f64>) -> String {
    match x.filter(|x| x.is_finite()) {
        None => "–".into(),
        Some(0.0) => "0".into(),
        Some(x) if x.abs() >= 100.0 => format!("{x:.1}"),
        Some(x) if x.abs() >= 1.0 => format!("{x:.2}"),
        Some(x) => format!("{x:.3}"),
    }
}

fn raw(x: Option<f64>) -> String {
    x.filter(|x| x.is_finite()).map(|x| x.to_string()).unwrap_or_default()
}

pub struct Cell {
    pub shown: String,
    pub raw: String,
}

fn cell(x: Option<f64>) -> Cell {
    Cell {
        shown: show(x),
        raw: raw(x),
    }
}

pub struct SummaryView {
    method: String,
    model: String,
    n: u64,
    participants: u64,
    trials: u64,
    estimate: Cell,
    sd: Cell,
    low: Cell,
    high: Cell,
    interval: &'static str,
    needed: String,
    note: String,
}

pub struct ComparisonView {
    pair: String,
    estimate: Cell,
    low: Cell,
    high: Cell,
    p: Cell,
    p_holm: Cell,
    g: Cell,
    test: &'static str,
    note: String,
}

pub struct VariableView {
    name: &'static str,
    label: &'static str,
    svg: String,
    summaries: Vec<SummaryView>,
    comparisons: Vec<ComparisonView>,
    omnibus: String,
    mixed: Option<MixedView>,
}

/// The mixed model of one variable, as a table of effects against the reference.
pub struct MixedView {
    reference: String,
    scale: &'static str,
    effects: Vec<MixedEffectView>,
    participant_sd: Cell,
    residual_sd: Cell,
    n_trials: u64,
    n_participants: u64,
    note: String,
}

pub struct MixedEffectView {
    method: String,
    estimate: Cell,
    se: Cell,
    low: Cell,
    high: Cell,
    p: Cell,
}

fn mixed_view(m: &MixedRow) -> MixedView {
    MixedView {
        reference: m.reference.clone().unwrap_or_else(|| "–".into()),
        scale: if m.log {
            "ln(ms): exp(effect) is a ratio of times"
        } else {
            "difference"
        },
        effects: m
            .effects
            .iter()
            .map(|e| MixedEffectView {
                method: e.method.clone(),
                estimate: cell(Some(e.estimate)),
                se: cell(Some(e.se)),
                low: cell(Some(e.ci_low)),
                high: cell(Some(e.ci_high)),
                p: cell(Some(e.p)),
            })
            .collect(),
        participant_sd: cell(m.participant_sd),
        residual_sd: cell(m.residual_sd),
        n_trials: m.n_trials,
        n_participants: m.n_participants,
        note: m.note.clone().unwrap_or_default(),
    }
}

pub struct SideView {
    method: String,
    n: u64,
    participants: u64,
    accuracy: String,
    time: String,
}

pub struct PartView {
    name: &'static str,
    accuracy_label: &'static str,
    tradeoff: String,
    side: Vec<SideView>,
    variables: Vec<VariableView>,
}

#[derive(Template)]
#[template(path = "admin/results.html")]
struct ResultsPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    slug: &'a str,
    title: &'a str,
    confidence: String,
    rate: &'static str,
    by_model: bool,
    unit: &'static str,
    unit_label: &'static str,
    hw_deg: f64,
    hw_rate: f64,
    hw_time: f64,
    trials: u64,
    /// When the mixed models shown were fitted, and whether a newer fit is coming.
    mixed_status: String,
    mixed_pending: bool,
    /// What the report left out, with why (signed tilt errors, times that cannot be).
    left_out: Vec<String>,
    parts: Vec<PartView>,
}

fn bar(s: &Summary) -> Bar {
    Bar {
        label: s.method.clone(),
        n: s.n,
        estimate: s.estimate,
        low: s.ci_low,
        high: s.ci_high,
    }
}

fn with_interval(s: Option<&Summary>) -> String {
    match s {
        Some(s) => match (s.estimate, s.ci_low, s.ci_high) {
            (Some(e), Some(l), Some(h)) => format!("{} [{}, {}]", show(Some(e)), show(Some(l)), show(Some(h))),
            (Some(e), _, _) => format!("{} ({})", show(Some(e)), s.note.as_deref().unwrap_or("no interval")),
            _ => "no data".into(),
        },
        None => "no data".into(),
    }
}

/// The study's methods in the report's order (by name): each gets a place in every
/// chart and table, "no data" until it has some.
fn study_methods(study: &Study) -> Vec<String> {
    let mut m: Vec<String> = study.package.methods.iter().map(|m| m.name().to_string()).collect();
    m.sort();
    m
}

fn interval_svg(r: &Report, part: analysis::Part, variable: &analysis::Variable, methods: &[String]) -> String {
    let found = r.of(part, variable.var);
    let bars: Vec<Bar> = methods
        .iter()
        .map(|m| match found.pooled_of(m) {
            Some(s) => bar(s),
            None => Bar {
                label: m.clone(),
                n: 0,
                estimate: None,
                low: None,
                high: None,
            },
        })
        .collect();
    plot::interval_chart(
        &format!(
            "{part}: {} ({:.0} % CI, {})",
            variable.label,
            r.confidence * 100.0,
            r.unit.label()
        ),
        variable.label,
        &bars,
        ValueAxis::of(variable),
    )
}

fn tradeoff_svg(r: &Report, part: analysis::Part) -> String {
    let acc = part.accuracy().info();
    let times = r.of(part, analysis::Var::Time);
    let points: Vec<TradeoffPoint> = r
        .of(part, acc.var)
        .pooled()
        .filter_map(|a| {
            times.pooled_of(&a.method).map(|t| TradeoffPoint {
                label: a.method.clone(),
                time: bar(t),
                accuracy: bar(a),
            })
        })
        .collect();
    plot::tradeoff_chart(
        &format!(
            "{part}: accuracy against time ({:.0} % CIs, {})",
            r.confidence * 100.0,
            r.unit.label()
        ),
        "completion time (ms, geometric mean)",
        acc.label,
        &points,
        ValueAxis::Log,
        ValueAxis::of(acc),
    )
}

pub async fn page(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(q): Query<ResultsQuery>,
) -> PageResult {
    let study = a.study()?;
    let options = q.options()?;
    let cached = report(&state, study, &options).await?;
    let r = &*cached.report;
    let (hw_deg, hw_rate, hw_time) = (
        q.hw_deg.filter(|x| *x > 0.0 && x.is_finite()).unwrap_or(5.0),
        q.hw_rate.filter(|x| *x > 0.0 && *x < 1.0).unwrap_or(0.05),
        q.hw_time.filter(|x| *x > 0.0 && x.is_finite()).unwrap_or(0.10),
    );
    let methods = study_methods(study);
    let mut parts = Vec::new();
    for part in analysis::Part::ALL {
        if !r.has(part) {
            continue;
        }
        let acc = part.accuracy().info();
        let times = r.of(part, analysis::Var::Time);
        let accs = r.of(part, acc.var);
        let side = methods
            .iter()
            .map(|m| {
                let a = accs.pooled_of(m);
                let t = times.pooled_of(m);
                SideView {
                    method: m.to_string(),
                    n: a.or(t).map(|s| s.n).unwrap_or(0),
                    participants: a.or(t).map(|s| s.participants).unwrap_or(0),
                    accuracy: with_interval(a),
                    time: with_interval(t),
                }
            })
            .collect();
        let mut variables = Vec::new();
        for v in &VARIABLES {
            let of = r.of(part, v.var);
            if of.is_empty() {
                continue;
            }
            let hw = match v.scale {
                Scale::Mean => hw_deg,
                Scale::Rate => hw_rate,
                Scale::LogMean => hw_time,
            };
            let summaries = of
                .summaries
                .iter()
                .map(|s| SummaryView {
                    method: s.method.clone(),
                    model: s.model.clone().unwrap_or_else(|| "all".into()),
                    n: s.n,
                    participants: s.participants,
                    trials: s.trials,
                    estimate: cell(s.estimate),
                    sd: cell(s.sd),
                    low: cell(s.ci_low),
                    high: cell(s.ci_high),
                    interval: s.interval,
                    needed: analysis::participants_needed(s, options.unit, hw, r.confidence)
                        .map(|n| match n.saturating_sub(s.participants) {
                            0 => format!("{n} (reached)"),
                            more => format!("{n} ({more} more)"),
                        })
                        .unwrap_or_else(|e| format!("– ({e})")),
                    note: s.note.clone().unwrap_or_default(),
                })
                .collect();
            let comparisons = of
                .comparisons
                .iter()
                .map(|c| ComparisonView {
                    pair: format!("{} vs {}", c.a, c.b),
                    estimate: cell(c.estimate),
                    low: cell(c.ci_low),
                    high: cell(c.ci_high),
                    p: cell(c.p),
                    p_holm: cell(c.p_holm),
                    g: cell(c.hedges_g),
                    test: c.test,
                    note: c.note.clone().unwrap_or_default(),
                })
                .collect();
            let omnibus = of
                .omnibus
                .map(|o| match (o.statistic, o.p) {
                    (Some(s), Some(p)) => format!(
                        "{}: statistic {}, df {}{}, p = {}",
                        o.test,
                        show(Some(s)),
                        show(o.df1),
                        o.df2.map(|d| format!(" and {}", show(Some(d)))).unwrap_or_default(),
                        show(Some(p))
                    ),
                    _ => format!("{}: {}", o.test, o.note.as_deref().unwrap_or("not computed")),
                })
                .unwrap_or_else(|| "one method only: no omnibus test".into());
            let mixed = of.mixed.map(mixed_view);
            variables.push(VariableView {
                name: v.name,
                label: v.label,
                svg: interval_svg(r, part, v, &methods),
                summaries,
                comparisons,
                omnibus,
                mixed,
            });
        }
        parts.push(PartView {
            name: part.as_str(),
            accuracy_label: acc.label,
            tradeoff: tradeoff_svg(r, part),
            side,
            variables,
        });
    }
    html(ResultsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &study.slug,
        title: &study.title,
        confidence: format!("{:.2}", options.confidence),
        rate: options.rate_interval.name(),
        by_model: options.by_model,
        unit: options.unit.name(),
        unit_label: options.unit.label(),
        hw_deg,
        hw_rate,
        hw_time,
        trials: r.trials,
        mixed_status: match (&cached.mixed_fitted_at, cached.mixed_pending) {
            (Some(at), false) => format!("The mixed models below were fitted at {at} on the trials above."),
            (Some(at), true) => format!(
                "The mixed models below were fitted at {at}, before the latest trials or exclusions: a fit of the data above is on its way (reload in a moment)."
            ),
            (None, _) => {
                "The mixed models are being fitted on the trials above: reload in a moment to see them.".into()
            }
        },
        mixed_pending: cached.mixed_pending,
        left_out: r
            .left_out
            .iter()
            .map(|l| format!("{} {} values: {}", l.values, l.variable, l.reason))
            .collect(),
        parts,
    })
}

/// The report as `diaphane analyze --format json` prints it.
pub async fn json(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(q): Query<ResultsQuery>,
) -> Result<Response, HtmlError> {
    // Whole: the JSON is what `diaphane analyze` prints, mixed models of these trials
    // included, so it waits for their fit.
    let r = state
        .store
        .cached_report_complete(a.study()?, &q.options()?)
        .await
        .map_err(|e| HtmlError(ApiError::Internal(e.to_string())))?;
    let mut resp = axum::Json(&*r.report).into_response();
    resp.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(resp)
}

/// One chart alone: `{variable}.svg` or `tradeoff.svg`.
pub async fn plot(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, part, file)): Path<(String, String, String)>,
    Query(q): Query<ResultsQuery>,
) -> Result<Response, HtmlError> {
    let not_found = || HtmlError(ApiError::NotFound(format!("no plot {part}/{file}")));
    let name = file.strip_suffix(".svg").ok_or_else(not_found)?;
    let p = analysis::Part::parse(&part).ok_or_else(not_found)?;
    let study = a.study()?;
    let cached = report(&state, study, &q.options()?).await?;
    let r = &*cached.report;
    let svg = if name == "tradeoff" {
        tradeoff_svg(r, p)
    } else {
        interval_svg(
            r,
            p,
            analysis::variable(name).ok_or_else(not_found)?,
            &study_methods(study),
        )
    };
    let mut resp = (StatusCode::OK, svg).into_response();
    resp.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("image/svg+xml; charset=utf-8"),
    );
    resp.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    Ok(resp)
}
