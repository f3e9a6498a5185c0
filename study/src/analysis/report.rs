//! The report side: per group a summary, pairwise comparisons, the omnibus test and the
//! mixed models, at the unit of inference the options name.

use super::*;

/// What one observation of a summary, a comparison or an omnibus test is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Unit {
    /// One value per participant (the design's independent unit): the default.
    #[default]
    Participant,
    /// Every trial counted as an independent observation (the thesis's analysis).
    Trial,
}

impl Unit {
    pub fn name(self) -> &'static str {
        match self {
            Unit::Participant => "participant",
            Unit::Trial => "trial",
        }
    }

    pub fn parse(s: &str) -> Option<Unit> {
        match s {
            "participant" => Some(Unit::Participant),
            "trial" => Some(Unit::Trial),
            _ => None,
        }
    }

    /// How a table or chart says which unit it counts.
    pub fn label(self) -> &'static str {
        match self {
            Unit::Participant => "participant-level (n = participants)",
            Unit::Trial => "trial-level (n = trials, each counted as independent)",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    pub confidence: f64,
    pub rate_interval: RateInterval,
    pub by_model: bool,
    pub unit: Unit,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            confidence: 0.95,
            rate_interval: RateInterval::AdjustedWald,
            by_model: false,
            unit: Unit::Participant,
        }
    }
}

impl Dataset {
    /// The statistics of everything added.
    pub fn report(&self, options: &Options) -> Result<Report, NoEstimate> {
        self.report_with(options, true)
    }

    pub(crate) fn report_with(&self, options: &Options, with_mixed: bool) -> Result<Report, NoEstimate> {
        stats::check_confidence(options.confidence)?;
        let c = options.confidence;
        let mut summaries = Vec::new();
        let mut comparisons = Vec::new();
        let mut omnibus = Vec::new();
        // What each group contributes as observations: its trials, or one value per
        // participant.
        let participants = self.participants.len();
        let participant_rank = self.participants.ranks();
        let units = |k: &Key, g: &Group| -> Vec<f64> {
            match options.unit {
                Unit::Trial => g.in_participant_order(&participant_rank),
                Unit::Participant => g.per_participant(VARIABLES[k.1].scale, &participant_rank),
            }
        };
        // Pooled summaries first (model none), then per model, each in key order.
        let keyed = self.keyed_groups();
        let pooled: Vec<(&Key, &Group)> = keyed
            .iter()
            .filter(|(k, _)| k.3.is_none())
            .map(|(k, g)| (k, *g))
            .collect();
        let per_model: Vec<(&Key, &Group)> = keyed
            .iter()
            .filter(|(k, _)| k.3.is_some())
            .map(|(k, g)| (k, *g))
            .collect();
        let mut pooled_units: Vec<Vec<f64>> = Vec::with_capacity(pooled.len());
        for (k, g) in &pooled {
            let xs = units(k, g);
            summaries.push(summarise(k, g, &xs, participants, options));
            pooled_units.push(xs);
        }
        for (k, g) in &per_model {
            summaries.push(summarise(k, g, &units(k, g), participants, options));
        }
        // Comparisons and the omnibus test per (part, variable), over pooled groups.
        let mut by_variable: BTreeMap<(usize, usize), Vec<(&str, &[f64])>> = BTreeMap::new();
        for ((k, _), xs) in pooled.iter().zip(&pooled_units) {
            by_variable
                .entry((k.0, k.1))
                .or_default()
                .push((k.2.as_str(), xs.as_slice()));
        }
        for ((part, var), groups) in &by_variable {
            let variable = &VARIABLES[*var];
            let first = comparisons.len();
            for i in 0..groups.len() {
                for j in i + 1..groups.len() {
                    comparisons.push(compare(
                        Part::ALL[*part],
                        variable,
                        groups[i],
                        groups[j],
                        c,
                        options.unit,
                    ));
                }
            }
            let family: Vec<usize> = (first..comparisons.len())
                .filter(|&i| comparisons[i].p.is_some())
                .collect();
            let adjusted = stats::holm(
                &family
                    .iter()
                    .map(|&i| comparisons[i].p.unwrap_or(1.0))
                    .collect::<Vec<_>>(),
            );
            for (&i, p) in family.iter().zip(adjusted) {
                comparisons[i].p_holm = Some(p);
            }
            if groups.len() >= 2 {
                omnibus.push(omnibus_test(Part::ALL[*part], variable, groups, options.unit));
            }
        }
        let left_out = [
            (self.times_not_positive > 0).then_some(LeftOut {
                variable: Var::Time,
                values: self.times_not_positive,
                reason: "not positive: a completion time must be > 0 to be averaged on the log scale",
            }),
            (self.times_implausible > 0).then_some(LeftOut {
                variable: Var::Time,
                values: self.times_implausible,
                reason: "implausible: below 50 ms or above 30 minutes (quality::MIN_PLAUSIBLE_TIME_MS, MAX_PLAUSIBLE_TIME_MS)",
            }),
            (self.signed_tilts > 0).then_some(LeftOut {
                variable: Var::TiltError,
                values: self.signed_tilts,
                reason: SIGNED_TILT_NOT_SUMMARISED,
            }),
        ]
        .into_iter()
        .flatten()
        .collect();
        Ok(Report {
            unit: options.unit,
            confidence: c,
            rate_interval: options.rate_interval,
            trials: self.trials,
            left_out,
            summaries,
            comparisons,
            omnibus,
            mixed: if with_mixed { self.mixed_models(c) } else { Vec::new() },
        })
    }

    /// The mixed model of every (part, continuous variable), with methods and models as
    /// levels in name order. The fits are independent, so they run on the machine's
    /// cores side by side; each is the same computation as alone.
    pub(crate) fn mixed_models(&self, confidence: f64) -> Vec<MixedRow> {
        self.mixed_view(&self.model_rows).fit(confidence)
    }

    pub(crate) fn mixed_view<'a>(&'a self, rows: &'a BTreeMap<(usize, usize), Vec<ModelRow>>) -> MixedView<'a> {
        let method_rank = self.methods.ranks();
        let mut method_names = vec![String::new(); method_rank.len()];
        for (i, &r) in method_rank.iter().enumerate() {
            method_names[r as usize] = self.methods.name(i as u32).to_string();
        }
        MixedView {
            rows,
            method_rank,
            model_rank: self.models.ranks(),
            participant_rank: self.participants.ranks(),
            method_names,
            participants: self.participants.len(),
            trials: self.trials,
        }
    }

    /// [`Dataset::report`] without its mixed models (`mixed` is empty): what a results
    /// page shows at once, while [`Dataset::mixed_input`]'s fits run in the background.
    pub fn report_without_mixed(&self, options: &Options) -> Result<Report, NoEstimate> {
        self.report_with(options, false)
    }

    /// What the mixed models need, copied out of the dataset (the rows by part and
    /// variable, the ranks and names), to be fitted elsewhere while the dataset goes on
    /// changing: `mixed_input().fit(c)` is `report(…).mixed`, bit for bit.
    pub fn mixed_input(&self) -> MixedInput {
        let v = self.mixed_view(&self.model_rows);
        MixedInput {
            rows: self.model_rows.clone(),
            method_rank: v.method_rank,
            model_rank: v.model_rank,
            participant_rank: v.participant_rank,
            method_names: v.method_names,
            participants: v.participants,
            trials: v.trials,
        }
    }
}

/// The mixed models' inputs, owned ([`Dataset::mixed_input`]).
pub struct MixedInput {
    pub(crate) rows: BTreeMap<(usize, usize), Vec<ModelRow>>,
    pub(crate) method_rank: Vec<u32>,
    pub(crate) model_rank: Vec<u32>,
    pub(crate) participant_rank: Vec<u32>,
    pub(crate) method_names: Vec<String>,
    pub(crate) participants: usize,
    pub(crate) trials: u64,
}

impl MixedInput {
    /// Every mixed model, as [`Dataset::report`] has them.
    pub fn fit(&self, confidence: f64) -> Vec<MixedRow> {
        MixedView {
            rows: &self.rows,
            method_rank: self.method_rank.clone(),
            model_rank: self.model_rank.clone(),
            participant_rank: self.participant_rank.clone(),
            method_names: self.method_names.clone(),
            participants: self.participants,
            trials: self.trials,
        }
        .fit(confidence)
    }
}

/// The mixed models' inputs, borrowed or not.
pub(crate) struct MixedView<'a> {
    pub(crate) rows: &'a BTreeMap<(usize, usize), Vec<ModelRow>>,
    pub(crate) method_rank: Vec<u32>,
    pub(crate) model_rank: Vec<u32>,
    pub(crate) participant_rank: Vec<u32>,
    pub(crate) method_names: Vec<String>,
    pub(crate) participants: usize,
    pub(crate) trials: u64,
}

impl MixedView<'_> {
    pub(crate) fn fit(&self, confidence: f64) -> Vec<MixedRow> {
        let ranks = crate::mixed::Ranks {
            method: &self.method_rank,
            model: &self.model_rank,
            participant: &self.participant_rank,
        };
        let method_names = &self.method_names;
        let one = |(&(part, var), rows): (&(usize, usize), &Vec<ModelRow>)| -> MixedRow {
            let data = rows.as_slice();
            let variable = &VARIABLES[var];
            let mut row = MixedRow {
                part: Part::ALL[part],
                variable: variable.var,
                reference: None,
                log: variable.scale == Scale::LogMean,
                effects: Vec::new(),
                participant_sd: None,
                residual_sd: None,
                n_trials: data.len() as u64,
                n_participants: {
                    let mut seen = vec![false; self.participants];
                    data.iter()
                        .filter(|o| !std::mem::replace(&mut seen[o.participant as usize], true))
                        .count() as u64
                },
                note: None,
            };
            match crate::mixed::fit_ranked(data, &ranks, confidence) {
                Ok(f) => {
                    row.reference = Some(method_names[f.reference as usize].to_string());
                    row.effects = f
                        .effects
                        .iter()
                        .map(|e| MixedEffect {
                            method: method_names[e.method as usize].to_string(),
                            estimate: e.estimate,
                            se: e.se,
                            ci_low: e.ci_low,
                            ci_high: e.ci_high,
                            p: e.p,
                        })
                        .collect();
                    row.participant_sd = Some(f.participant_sd);
                    row.residual_sd = Some(f.residual_sd);
                }
                Err(e) => row.note = Some(e.0),
            }
            row
        };
        let work: Vec<(&(usize, usize), &Vec<ModelRow>)> = self.rows.iter().collect();
        let threads = std::thread::available_parallelism()
            .map_or(1, |n| n.get())
            .min(work.len());
        if threads <= 1 || self.trials < PARALLEL_FROM_TRIALS {
            return work.into_iter().map(one).collect();
        }
        // Fit i on thread i mod threads; the rows go back in their order.
        let mut rows: Vec<Option<MixedRow>> = vec![None; work.len()];
        std::thread::scope(|scope| {
            let handles: Vec<_> = (0..threads)
                .map(|t| {
                    let work = &work;
                    let one = &one;
                    scope.spawn(move || {
                        (t..work.len())
                            .step_by(threads)
                            .map(|i| (i, one(work[i])))
                            .collect::<Vec<_>>()
                    })
                })
                .collect();
            for h in handles {
                for (i, row) in h.join().expect("a mixed-model fit panicked") {
                    rows[i] = Some(row);
                }
            }
        });
        rows.into_iter().map(|r| r.expect("every fit ran")).collect()
    }
}

/// Below this many trials the fits run one after the other: a thread costs more than a
/// small fit.
pub(crate) const PARALLEL_FROM_TRIALS: u64 = 20_000;

/// What `diaphane analyze --format json` prints and the dashboard shows.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Report {
    /// `participant` or `trial`: what `n` counts and what the intervals and tests treat
    /// as independent observations.
    pub unit: Unit,
    pub confidence: f64,
    pub rate_interval: RateInterval,
    /// Trials analysed (practice and excluded participants left out).
    pub trials: u64,
    /// Values that were present but could not be used, with why.
    pub left_out: Vec<LeftOut>,
    pub summaries: Vec<Summary>,
    pub comparisons: Vec<ComparisonRow>,
    pub omnibus: Vec<OmnibusRow>,
    pub mixed: Vec<MixedRow>,
}

/// What a report says of one variable of one part: its rows of every table.
#[derive(Clone, Debug, PartialEq)]
pub struct Of<'r> {
    /// Pooled over models first, then by model, in the report's order.
    pub summaries: Vec<&'r Summary>,
    pub comparisons: Vec<&'r ComparisonRow>,
    pub omnibus: Option<&'r OmnibusRow>,
    pub mixed: Option<&'r MixedRow>,
}

impl Of<'_> {
    /// The summaries pooled over models (one a method).
    pub fn pooled(&self) -> impl Iterator<Item = &Summary> + '_ {
        self.summaries.iter().copied().filter(|s| s.model.is_none())
    }

    /// The pooled summary of `method`, if the report has one.
    pub fn pooled_of(&self, method: &str) -> Option<&Summary> {
        self.pooled().find(|s| s.method == method)
    }

    pub fn is_empty(&self) -> bool {
        self.summaries.is_empty()
    }
}

impl Report {
    /// Its rows of `variable` in `part`, from every table.
    pub fn of(&self, part: Part, variable: Var) -> Of<'_> {
        Of {
            summaries: self
                .summaries
                .iter()
                .filter(|s| s.part == part && s.variable == variable)
                .collect(),
            comparisons: self
                .comparisons
                .iter()
                .filter(|c| c.part == part && c.variable == variable)
                .collect(),
            omnibus: self.omnibus.iter().find(|o| o.part == part && o.variable == variable),
            mixed: self.mixed.iter().find(|m| m.part == part && m.variable == variable),
        }
    }

    /// Whether any summary is of `part`.
    pub fn has(&self, part: Part) -> bool {
        self.summaries.iter().any(|s| s.part == part)
    }
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LeftOut {
    pub variable: Var,
    pub values: u64,
    pub reason: &'static str,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    pub part: Part,
    pub variable: Var,
    pub method: String,
    pub model: Option<String>,
    /// Observations the interval is computed from: participants, or trials.
    pub n: u64,
    pub participants: u64,
    /// Trials behind them.
    pub trials: u64,
    pub estimate: Option<f64>,
    pub sd: Option<f64>,
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
    pub interval: &'static str,
    pub note: Option<String>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ComparisonRow {
    pub part: Part,
    pub variable: Var,
    pub a: String,
    pub b: String,
    /// Observations on each side: participants, or trials.
    pub n_a: u64,
    pub n_b: u64,
    pub estimate: Option<f64>,
    pub ci_low: Option<f64>,
    pub ci_high: Option<f64>,
    pub p: Option<f64>,
    pub p_holm: Option<f64>,
    pub test: &'static str,
    /// Hedges' g (a − b over the pooled SD), for means and participants' rates.
    pub hedges_g: Option<f64>,
    pub note: Option<String>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct OmnibusRow {
    pub part: Part,
    pub variable: Var,
    /// `welch-anova` (means; participants' rates), `welch-anova-log` (log times),
    /// `chi-square` (rates at trial level).
    pub test: &'static str,
    pub statistic: Option<f64>,
    pub df1: Option<f64>,
    /// Welch's denominator degrees of freedom; none for χ².
    pub df2: Option<f64>,
    pub p: Option<f64>,
    pub note: Option<String>,
}

/// The mixed model of one continuous variable: `value ~ method + model + (1 |
/// participant)` by REML, each method's effect against `reference` with a Wald z
/// interval and p (on ln(time) when `log`: an effect e is a ratio exp(e)).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MixedRow {
    pub part: Part,
    pub variable: Var,
    pub reference: Option<String>,
    pub log: bool,
    pub effects: Vec<MixedEffect>,
    pub participant_sd: Option<f64>,
    pub residual_sd: Option<f64>,
    pub n_trials: u64,
    pub n_participants: u64,
    pub note: Option<String>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MixedEffect {
    pub method: String,
    pub estimate: f64,
    pub se: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub p: f64,
}

pub(crate) fn interval_name(scale: Scale, options: &Options) -> &'static str {
    match (scale, options.unit) {
        (Scale::Mean, _) | (Scale::Rate, Unit::Participant) => "t",
        (Scale::LogMean, _) => "log-t",
        (Scale::Rate, Unit::Trial) => options.rate_interval.name(),
    }
}

/// A summary of `xs`, the group's observations in the report's unit.
pub(crate) fn summarise(k: &Key, g: &Group, xs: &[f64], participants: usize, options: &Options) -> Summary {
    let variable = &VARIABLES[k.1];
    let c = options.confidence;
    let n = xs.len() as u64;
    let mut clamped = false;
    let mut cut = false;
    let (estimate, sd, interval) = match (variable.scale, options.unit) {
        (Scale::Mean, _) => {
            // Cut to the variable's range, where the mean lies (the module's notes).
            let (lo, hi) = domain(variable.var);
            let i = stats::mean_t(xs, c).map(|i| {
                let (i, was) = i.within(lo, hi);
                cut = was;
                i
            });
            (stats::mean(xs), stats::sd(xs), i)
        }
        (Scale::LogMean, _) => {
            let logs: Vec<f64> = xs.iter().map(|x| x.ln()).collect();
            // Cut to the plausible times, where their geometric mean lies (n = 2 gave
            // "0.001 to 3.3e10 ms").
            let (lo, hi) = domain(variable.var);
            let i = stats::geometric_mean_t(xs, c).map(|i| {
                let (i, was) = i.within(lo, hi);
                cut = was;
                i
            });
            (stats::mean(&logs).map(f64::exp), stats::sd(&logs), i)
        }
        (Scale::Rate, Unit::Participant) => {
            // Participants' proportions: a t interval, kept within [0, 1].
            let i = stats::mean_t(xs, c).map(|i| {
                clamped = i.low < 0.0 || i.high > 1.0;
                stats::Interval {
                    low: i.low.max(0.0),
                    high: i.high.min(1.0),
                    ..i
                }
            });
            (stats::mean(xs), stats::sd(xs), i)
        }
        (Scale::Rate, Unit::Trial) => {
            let x = xs.iter().filter(|v| **v == 1.0).count() as u64;
            let i = stats::proportion(x, n, c, options.rate_interval);
            (
                i.clone().map(|i| i.estimate),
                Err(NoEstimate("rates have no SD".into())),
                i,
            )
        }
    };
    let note = match (&estimate, &interval) {
        (Err(e), _) | (Ok(_), Err(e)) => Some(e.0.clone()),
        _ if sd.as_ref().is_ok_and(|s| *s == 0.0) => Some("every value is the same: the interval has no width".into()),
        _ if clamped => Some("the t interval of the participants' proportions is cut to [0, 1]".into()),
        _ if cut => {
            let (lo, hi) = domain(variable.var);
            Some(if variable.scale == Scale::LogMean {
                format!("the interval is cut to [{lo}, {hi}] ms, the plausible times, where their geometric mean lies")
            } else {
                format!("the t interval is cut to [{lo}, {hi}]°, the range of the values and of their mean")
            })
        }
        _ => None,
    };
    Summary {
        part: Part::ALL[k.0],
        variable: variable.var,
        method: k.2.clone(),
        model: k.3.clone(),
        n,
        participants: g.participants(participants) as u64,
        trials: g.values.len() as u64,
        estimate: estimate.ok(),
        sd: sd.ok(),
        ci_low: interval.as_ref().ok().map(|i| i.low),
        ci_high: interval.as_ref().ok().map(|i| i.high),
        interval: interval_name(variable.scale, options),
        note,
    }
}

pub(crate) fn compare(
    part: Part,
    variable: &Variable,
    a: (&str, &[f64]),
    b: (&str, &[f64]),
    c: f64,
    unit: Unit,
) -> ComparisonRow {
    let (xa, xb) = (a.1, b.1);
    let errors = |xs: &[f64]| xs.iter().filter(|v| **v == 1.0).count() as u64;
    let mut cut = None;
    let (result, test, g) = match (variable.scale, unit) {
        (Scale::Mean, _) => {
            // A difference of two means in [lo, hi] lies in [−(hi − lo), hi − lo].
            let (lo, hi) = domain(variable.var);
            let w = hi - lo;
            let result = stats::welch(xa, xb, c).map(|r| {
                let (r, was) = r.within(-w, w);
                cut = was.then_some(w);
                r
            });
            (result, "welch", stats::hedges_g(xa, xb).ok())
        }
        (Scale::Rate, Unit::Participant) => {
            // A difference of two proportions lies in [−1, 1].
            let result = stats::welch(xa, xb, c).map(|r| {
                let (r, was) = r.within(-1.0, 1.0);
                cut = was.then_some(1.0);
                r
            });
            (result, "welch", stats::hedges_g(xa, xb).ok())
        }
        (Scale::LogMean, _) => {
            // A ratio of two geometric means of times in [lo, hi] lies in [lo/hi, hi/lo].
            let (lo, hi) = domain(variable.var);
            let result = stats::welch_log(xa, xb, c).map(|r| {
                let (r, was) = r.within(lo / hi, hi / lo);
                cut = was.then_some(hi / lo);
                r
            });
            (result, "welch-log", None)
        }
        (Scale::Rate, Unit::Trial) => (
            stats::newcombe(errors(xa), xa.len() as u64, errors(xb), xb.len() as u64, c),
            "newcombe",
            None,
        ),
    };
    ComparisonRow {
        part,
        variable: variable.var,
        a: a.0.to_string(),
        b: b.0.to_string(),
        n_a: xa.len() as u64,
        n_b: xb.len() as u64,
        estimate: result.as_ref().ok().map(|r| r.estimate),
        ci_low: result.as_ref().ok().map(|r| r.low),
        ci_high: result.as_ref().ok().map(|r| r.high),
        p: result.as_ref().ok().map(|r| r.p),
        p_holm: None,
        test,
        hedges_g: g,
        note: match (result, cut) {
            (Err(e), _) => Some(e.0),
            (Ok(_), Some(w)) if variable.scale == Scale::LogMean => Some(format!(
                "the interval is cut to [1/{w}, {w}], the range of a ratio of two plausible times"
            )),
            (Ok(_), Some(_)) if variable.scale == Scale::Rate => {
                Some("the interval is cut to [−1, 1], the range of a difference of two proportions".into())
            }
            (Ok(_), Some(w)) => Some(format!(
                "the interval is cut to [−{w}, {w}]°, the range of a difference of two means"
            )),
            (Ok(_), None) => None,
        },
    }
}

pub(crate) fn omnibus_test(part: Part, variable: &Variable, groups: &[(&str, &[f64])], unit: Unit) -> OmnibusRow {
    let (result, test) = match (variable.scale, unit) {
        (Scale::Mean, _) | (Scale::Rate, Unit::Participant) => {
            let gs: Vec<&[f64]> = groups.iter().map(|g| g.1).collect();
            (stats::welch_anova(&gs), "welch-anova")
        }
        (Scale::LogMean, _) => {
            let logs: Vec<Vec<f64>> = groups.iter().map(|g| g.1.iter().map(|x| x.ln()).collect()).collect();
            let gs: Vec<&[f64]> = logs.iter().map(|g| g.as_slice()).collect();
            (stats::welch_anova(&gs), "welch-anova-log")
        }
        (Scale::Rate, Unit::Trial) => {
            let table: Vec<(u64, u64)> = groups
                .iter()
                .map(|g| (g.1.iter().filter(|v| **v == 1.0).count() as u64, g.1.len() as u64))
                .collect();
            (stats::chi_square_rates(&table), "chi-square")
        }
    };
    OmnibusRow {
        part,
        variable: variable.var,
        test,
        statistic: result.as_ref().ok().map(|r| r.f),
        df1: result.as_ref().ok().map(|r| r.df1),
        df2: result.as_ref().ok().map(|r| r.df2).filter(|d| d.is_finite()),
        p: result.as_ref().ok().map(|r| r.p),
        note: result.err().map(|e| e.0),
    }
}

/// Participants needed in the summary's method for an interval of at most
/// `half_width` — degrees for means, a proportion for rates, a relative half-width on
/// the ratio scale for times (0.1: ±10 %) — from the current SD or proportion.
///
/// At participant level the SD is that of participants' values, so the count follows
/// directly (t interval of participants). At trial level the trials needed are divided
/// by the trials each participant contributes now, which assumes trials are
/// independent: an underestimate whenever participants differ.
pub fn participants_needed(s: &Summary, unit: Unit, half_width: f64, confidence: f64) -> Result<u64, NoEstimate> {
    let variable = s.variable.info();
    if s.participants == 0 || s.n == 0 {
        return Err(NoEstimate("no data".into()));
    }
    let sd = || s.sd.ok_or_else(|| NoEstimate("no SD yet (one participant)".into()));
    let needed = match (variable.scale, unit) {
        (Scale::Mean, _) | (Scale::Rate, Unit::Participant) => {
            stats::participants_for_mean(sd()?, half_width, confidence)?
        }
        (Scale::LogMean, _) => {
            if !(half_width > 0.0) {
                return Err(NoEstimate("the half-width must be > 0".into()));
            }
            stats::participants_for_mean(sd()?, (1.0 + half_width).ln(), confidence)?
        }
        (Scale::Rate, Unit::Trial) => stats::participants_for_rate(
            s.estimate.ok_or_else(|| NoEstimate("no estimate yet".into()))?,
            half_width,
            confidence,
        )?,
    };
    Ok(match unit {
        Unit::Participant => needed.max(2),
        Unit::Trial => {
            let per_participant = s.n as f64 / s.participants as f64;
            ((needed as f64 / per_participant).ceil() as u64).max(1)
        }
    })
}
