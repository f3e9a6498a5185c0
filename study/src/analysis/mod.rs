//! A study's results as statistics: per part × variable × method (and optionally per
//! model) an estimate with its interval, pairwise comparisons of the methods with
//! Holm-adjusted p, an omnibus test per variable, and a linear mixed model per
//! continuous variable. One computation for the dashboard (rows read from the store)
//! and for `diaphane analyze` (rows read from `trials.csv`), so both show the same
//! numbers: the CSV holds every value in its shortest round-trip form, and both paths
//! feed [`Dataset::add`] the same observations.
//!
//! Choices, written down (docs/study-server.md, "Statistics"):
//! - **The unit of inference is the participant** by default ([`Unit::Participant`]).
//!   The design is between-subject in the method (thesis 5.1, 5.3): trials of one
//!   participant are not independent observations of their method, and intervals that
//!   count them as such are far too narrow (a simulated null study in the thesis's
//!   design covers the true zero difference 59 % of the time at trial level, 95 % at
//!   participant level; `tests/analysis_reference.rs`). Each participant contributes one
//!   value per part × variable × method (× model): the mean of their trials, the
//!   geometric mean for times, the proportion for rates. Summaries, comparisons (Welch;
//!   Welch on logs for times, a ratio of geometric means) and the omnibus test (Welch's
//!   ANOVA) are computed over those values; `n` counts participants.
//! - [`Unit::Trial`] is the thesis's own analysis (sec. 5.5), kept and labelled as
//!   trial-level: `n` counts trials, rates get binomial intervals, Newcombe comparisons
//!   and a χ² test.
//! - The mixed model `value ~ method + model + (1 | participant)` (REML, Wald z; time on
//!   ln) uses every trial and the participant structure at once ([`crate::mixed`]); it
//!   is reported in both units, for every continuous variable.
//! - Practice trials and excluded participants' trials are left out.
//! - Methods are ordered by name, models by name, parts shape → depth → text; a
//!   comparison `a` vs `b` has `a` first in that order (estimate a − b, or a / b), and
//!   the mixed model's reference is the first method by name.
//! - Comparisons and omnibus tests pool the models (the design counterbalances them).
//! - `sd` is the SD on the scale of the interval: of the values (participant values at
//!   participant level) for `t`, of the logs for `log-t`; none for binomial intervals.
//! - **Intervals stay in their variable's range** ([`domain`]): an angle's t interval
//!   is cut to the range its values, and so their mean, lie in — [0, 180]° for the
//!   angular and absolute tilt errors, [0, 90]° for the absolute slant error,
//!   [−90, 90]° for the signed slant error — with a note, as the participants' rates'
//!   intervals are cut to [0, 1]; a comparison's interval to the range of a difference
//!   (± the range's width; [−1, 1] for rates). The true mean lies in the range, so the cut
//!   never removes it: the interval covers as often as before, and no angular-error
//!   interval reaches below 0°. (A log-scale interval, the other way to keep above 0,
//!   would change the estimate to a geometric mean, unlike the thesis's mean errors, and
//!   cannot take an error of exactly 0°.) A trial outside its variable's range is refused.
//!   Times' log-t intervals are cut the same way to the plausible times, [50 ms,
//!   30 min] (`quality::plausible_time_ms`: the others are left out), and ratios of two
//!   to [1/36000, 36000]: with two participants a log-t interval can otherwise run from
//!   a thousandth of a millisecond to a year.
//! - **Signed tilt error is not summarised**, only |tilt error| (`abs_tilt_error_deg`),
//!   as in the thesis. A tilt error is an angle on a circle: a mean on a line is wrong
//!   wherever errors pass ±180° (a "−343° to +322°" interval), and a circular mean does
//!   not rescue it, because the typical large tilt error of a gauge figure is a reversal
//!   by 180° (the convex–concave ambiguity): signed errors then gather at 0° and ±180°,
//!   their mean direction says nothing of either group and its interval, with a mean
//!   resultant near 0, is undefined or spans the circle; comparisons, omnibus tests and
//!   the mixed model would need circular counterparts too. |tilt error| (in [0, 180]°)
//!   counts a reversal as the 180° error it is. The signed values stay in `trials.csv`;
//!   the report counts them in `left_out`, with why.

use std::collections::BTreeMap;

use serde::Serialize;

use crate::stats::{self, NoEstimate, RateInterval};

mod reading;
mod table;

pub use reading::{
    CsvError, ExcludedNames, FORMULA_STARTS, protect_cell, read_csv, read_csv_bytes, read_csv_bytes_without,
    unprotect_cell,
};

pub use crate::part::{Part, Scale, VARIABLES, Var, Variable};

/// The variable of a `trials.csv` column name.
pub fn variable(name: &str) -> Option<&'static Variable> {
    Var::by_name(name).map(Var::info)
}

/// The values a variable can take, `(low, high)`: what the interval of its mean is cut
/// to, what a chart's axis stays within, and beyond which a trial is refused (times:
/// the plausible ones, `quality::plausible_time_ms`; others are left out rather than
/// refused). Angles are the scorer's: the angle between two normals is in [0, 180]°;
/// tilt differences are wrapped into [−180, 180); slants are in [0, 90]° (normals face
/// the viewer), so their differences are in [−90, 90]°.
pub fn domain(var: Var) -> (f64, f64) {
    match var {
        Var::AngleError | Var::AbsTiltError => (0.0, 180.0),
        Var::AbsSlantError => (0.0, 90.0),
        Var::TiltError => (-180.0, 180.0),
        Var::SlantError => (-90.0, 90.0),
        Var::DepthError | Var::TextError => (0.0, 1.0),
        Var::Time => (
            crate::quality::MIN_PLAUSIBLE_TIME_MS,
            crate::quality::MAX_PLAUSIBLE_TIME_MS,
        ),
    }
}

/// Why signed tilt errors are not summarised (the report's `left_out` says it).
pub const SIGNED_TILT_NOT_SUMMARISED: &str = "not summarised: tilt is an angle on a circle, and a gauge's large tilt errors are reversals by 180°, which a mean (linear or circular) of signed errors hides; |tilt error| (abs_tilt_error_deg) is summarised, as in the thesis";

/// A trial the analysis cannot take, and why (a rate that is not 0 or 1, a value that is
/// not finite, an unknown part).
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct BadObservation(pub String);

/// One trial, as the analysis sees it.
#[derive(Clone, Debug, Default)]
pub struct Observation {
    pub participant: String,
    pub method: String,
    pub model: String,
    pub part: String,
    /// By [`VARIABLES`] index; `None` where the trial has no value.
    pub values: [Option<f64>; VARIABLES.len()],
}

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

/// (part index, variable index, method, model or none for all models): a group as the
/// report names it.
type Key = (usize, usize, String, Option<String>);

/// A group by interned ids: (part, variable, method, model or [`POOLED`]).
type GroupId = (usize, usize, u32, u32);

/// The model slot of a group that pools every model.
const POOLED: u32 = u32::MAX;

/// A map with rustc's FxHash: the dataset hashes a few small ids or a short name per
/// trial, where SipHash's resistance to chosen keys buys nothing (the keys are the
/// analyst's own file) and costs a third of the reading time. Maps are only looked up,
/// never iterated, so the hash's order never shows.
pub(crate) type FastMap<K, V> = rustc_hash::FxHashMap<K, V>;

/// Names by id, ids in order of first appearance.
#[derive(Default)]
pub(crate) struct Interner {
    names: Vec<String>,
    ids: FastMap<String, u32>,
}

impl Interner {
    pub(crate) fn id(&mut self, name: &str) -> u32 {
        if let Some(&i) = self.ids.get(name) {
            return i;
        }
        let i = self.names.len() as u32;
        self.names.push(name.to_string());
        self.ids.insert(name.to_string(), i);
        i
    }

    fn len(&self) -> usize {
        self.names.len()
    }

    fn name(&self, id: u32) -> &str {
        &self.names[id as usize]
    }

    /// Each id's rank in name order (the report's order of methods and models).
    fn ranks(&self) -> Vec<u32> {
        let mut order: Vec<u32> = (0..self.names.len() as u32).collect();
        order.sort_by(|&a, &b| self.names[a as usize].cmp(&self.names[b as usize]));
        let mut rank = vec![0u32; order.len()];
        for (r, &i) in order.iter().enumerate() {
            rank[i as usize] = r as u32;
        }
        rank
    }
}

/// The values of one summary's trials, each with its participant.
#[derive(Default)]
struct Group {
    values: Vec<f64>,
    /// Interned participant of each value.
    who: Vec<u32>,
}

impl Group {
    /// Participants with at least one value (`participants`: how many there are in all).
    fn participants(&self, participants: usize) -> usize {
        let mut seen = vec![false; participants];
        let mut n = 0;
        for &w in &self.who {
            if !std::mem::replace(&mut seen[w as usize], true) {
                n += 1;
            }
        }
        n
    }

    /// One value per participant on the variable's own scale: the mean of their trials,
    /// the geometric mean for times, the proportion for rates; in participant rank
    /// order (`rank`: each interned participant's rank by name), each participant's
    /// trials summed in the order they were added. So the values, and every statistic
    /// of them, do not depend on how participants' trials interleave in the input.
    fn per_participant(&self, scale: Scale, rank: &[u32]) -> Vec<f64> {
        let participants = rank.len();
        let mut sum = vec![0.0; participants];
        let mut count = vec![0u32; participants];
        for (&w, &x) in self.who.iter().zip(&self.values) {
            let r = rank[w as usize] as usize;
            sum[r] += if scale == Scale::LogMean { x.ln() } else { x };
            count[r] += 1;
        }
        sum.iter()
            .zip(&count)
            .filter(|(_, c)| **c > 0)
            .map(|(s, &c)| {
                let mean = s / f64::from(c);
                if scale == Scale::LogMean { mean.exp() } else { mean }
            })
            .collect()
    }

    /// The trials' values in participant rank order, each participant's in the order
    /// they were added (a stable counting sort): the trial-level statistics then sum
    /// them in an order that does not depend on how participants interleave.
    fn in_participant_order(&self, rank: &[u32]) -> Vec<f64> {
        let mut start = vec![0usize; rank.len() + 1];
        for &w in &self.who {
            start[rank[w as usize] as usize + 1] += 1;
        }
        for i in 1..start.len() {
            start[i] += start[i - 1];
        }
        let mut out = vec![0.0; self.values.len()];
        for (&w, &x) in self.who.iter().zip(&self.values) {
            let slot = &mut start[rank[w as usize] as usize];
            out[*slot] = x;
            *slot += 1;
        }
        out
    }
}

/// A trial's value of one continuous variable for the mixed model (logs for times),
/// with this dataset's interned ids: fitted as it is ([`crate::mixed::fit_ranked`]).
type ModelRow = crate::mixed::Observation;

/// The groups one (part, method, model) feeds, per variable (`u32::MAX`: not made yet):
/// looked up once per trial instead of once per value.
#[derive(Clone, Copy)]
struct Cell {
    pooled: [u32; VARIABLES.len()],
    per_model: [u32; VARIABLES.len()],
}

/// Observations gathered into groups, ready to summarise.
pub struct Dataset {
    by_model: bool,
    groups: Vec<Group>,
    group_ids: Vec<GroupId>,
    group_of: FastMap<GroupId, u32>,
    cells: FastMap<(usize, u32, u32), Cell>,
    participants: Interner,
    methods: Interner,
    models: Interner,
    /// Per (part, continuous variable): every trial, for the mixed model.
    model_rows: BTreeMap<(usize, usize), Vec<ModelRow>>,
    trials: u64,
    /// Completion times that cannot be on the log scale (≤ 0: only possible in data
    /// stored before times were required to be positive), left out and reported.
    times_not_positive: u64,
    /// Times a person cannot have taken (`quality::plausible_time_ms`): left out too.
    times_implausible: u64,
    /// Signed tilt errors: read, not summarised ([`SIGNED_TILT_NOT_SUMMARISED`]).
    signed_tilts: u64,
    /// Per interned participant: [trials, times not positive, times implausible, signed
    /// tilts], so that [`Dataset::remove_participants`] takes back exactly what each
    /// one added.
    counted: Vec<[u64; 4]>,
}

/// Refuses values the variables cannot take: anything not finite, a rate that is not 0
/// or 1, an angle outside its [`domain`].
fn check_values(values: &[Option<f64>; VARIABLES.len()]) -> Result<(), BadObservation> {
    for (i, v) in values.iter().enumerate() {
        let Some(x) = *v else { continue };
        let var = &VARIABLES[i];
        if !x.is_finite() {
            return Err(BadObservation(format!("{} is not a finite number", var.name)));
        }
        if var.scale == Scale::Rate && x != 0.0 && x != 1.0 {
            return Err(BadObservation(format!("{} must be 0 or 1, got {x}", var.name)));
        }
        let (lo, hi) = domain(var.var);
        if var.scale == Scale::Mean && !(lo..=hi).contains(&x) {
            return Err(BadObservation(format!("{} must be in [{lo}, {hi}], got {x}", var.name)));
        }
    }
    Ok(())
}

impl Dataset {
    pub fn new(by_model: bool) -> Dataset {
        Dataset {
            by_model,
            groups: Vec::new(),
            group_ids: Vec::new(),
            group_of: FastMap::default(),
            cells: FastMap::default(),
            participants: Interner::default(),
            methods: Interner::default(),
            models: Interner::default(),
            model_rows: BTreeMap::new(),
            trials: 0,
            times_not_positive: 0,
            times_implausible: 0,
            signed_tilts: 0,
            counted: Vec::new(),
        }
    }

    /// Trials added.
    pub fn trials(&self) -> u64 {
        self.trials
    }

    /// Adds one trial; refuses values the variables cannot take (a rate that is not 0
    /// or 1, anything not finite, an unknown part). A time that is not positive is left
    /// out of `time_ms` (the trial's other values count) and reported in `left_out`.
    pub fn add(&mut self, o: &Observation) -> Result<(), BadObservation> {
        let part = Part::parse(&o.part)
            .ok_or_else(|| BadObservation(format!("part {:?} is not shape, depth or text", o.part)))?
            .index();
        if o.method.is_empty() {
            return Err(BadObservation("the method is empty".into()));
        }
        check_values(&o.values)?;
        let who = self.participants.id(&o.participant);
        let method = self.methods.id(&o.method);
        let model = self.models.id(&o.model);
        self.add_ids(part, who, method, model, &o.values);
        Ok(())
    }

    /// [`Dataset::add`] of a trial whose names are interned already and whose values
    /// are checked ([`check_values`]): what `read_csv` calls.
    fn add_ids(&mut self, part: usize, who: u32, method: u32, model: u32, values: &[Option<f64>; VARIABLES.len()]) {
        if who as usize >= self.counted.len() {
            self.counted.resize(who as usize + 1, [0; 4]);
        }
        let cell = *self.cells.entry((part, method, model)).or_insert(Cell {
            pooled: [u32::MAX; VARIABLES.len()],
            per_model: [u32::MAX; VARIABLES.len()],
        });
        let mut made = cell;
        for (i, v) in values.iter().enumerate() {
            let Some(x) = *v else { continue };
            let scale = VARIABLES[i].scale;
            if i == Var::TiltError.index() {
                self.signed_tilts += 1;
                self.counted[who as usize][3] += 1;
                continue;
            }
            if scale == Scale::LogMean && !(x > 0.0) {
                self.times_not_positive += 1;
                self.counted[who as usize][1] += 1;
                continue;
            }
            // The server marks such times itself; a CSV from elsewhere is held to the
            // same bounds (a 5e-324 ms time would make a method's mean time 1e-37 ms).
            if scale == Scale::LogMean && !crate::quality::plausible_time_ms(x) {
                self.times_implausible += 1;
                self.counted[who as usize][2] += 1;
                continue;
            }
            if made.pooled[i] == u32::MAX {
                made.pooled[i] = self.group((part, i, method, POOLED));
            }
            let g = &mut self.groups[made.pooled[i] as usize];
            g.values.push(x);
            g.who.push(who);
            if self.by_model {
                if made.per_model[i] == u32::MAX {
                    made.per_model[i] = self.group((part, i, method, model));
                }
                let g = &mut self.groups[made.per_model[i] as usize];
                g.values.push(x);
                g.who.push(who);
            }
            if scale != Scale::Rate {
                self.model_rows.entry((part, i)).or_default().push(ModelRow {
                    value: if scale == Scale::LogMean { x.ln() } else { x },
                    participant: who,
                    method,
                    model,
                });
            }
        }
        if made.pooled != cell.pooled || made.per_model != cell.per_model {
            self.cells.insert((part, method, model), made);
        }
        self.trials += 1;
        self.counted[who as usize][0] += 1;
    }

    /// Takes every trial of these participants (by name) out, as if they had never been
    /// added: the report is then the same, bit for bit, as that of a dataset that never
    /// had them (the others' trials keep their order, and a group left empty is not
    /// reported). Names it does not hold are ignored. What a results cache does when a
    /// participant is excluded or erased.
    pub fn remove_participants<'a>(&mut self, names: impl IntoIterator<Item = &'a str>) {
        let mut gone = vec![false; self.participants.len()];
        let mut any = false;
        for name in names {
            if let Some(&id) = self.participants.ids.get(name) {
                gone[id as usize] = true;
                any = true;
            }
        }
        if !any {
            return;
        }
        for g in &mut self.groups {
            if !g.who.iter().any(|&w| gone[w as usize]) {
                continue;
            }
            let mut keep = 0;
            for i in 0..g.who.len() {
                if !gone[g.who[i] as usize] {
                    g.who[keep] = g.who[i];
                    g.values[keep] = g.values[i];
                    keep += 1;
                }
            }
            g.who.truncate(keep);
            g.values.truncate(keep);
        }
        for rows in self.model_rows.values_mut() {
            rows.retain(|r| !gone[r.participant as usize]);
        }
        self.model_rows.retain(|_, rows| !rows.is_empty());
        for (id, c) in self.counted.iter_mut().enumerate() {
            if gone.get(id).copied().unwrap_or(false) {
                self.trials -= c[0];
                self.times_not_positive -= c[1];
                self.times_implausible -= c[2];
                self.signed_tilts -= c[3];
                *c = [0; 4];
            }
        }
    }

    /// The names of the participants who have trials here now.
    pub fn participant_names(&self) -> impl Iterator<Item = &str> {
        self.counted
            .iter()
            .enumerate()
            .filter(|(_, c)| c[0] > 0)
            .map(|(id, _)| self.participants.name(id as u32))
    }

    /// Appends the trials of `other` (read after this dataset's: a file's second half) as
    /// if they had been added here one by one: its names get this dataset's ids in the
    /// order `other` first saw them, and each group's values follow this dataset's. The
    /// result is the same, bit for bit, as one dataset that read both in turn.
    fn append(&mut self, other: Dataset) {
        let remap =
            |into: &mut Interner, from: &Interner| -> Vec<u32> { from.names.iter().map(|n| into.id(n)).collect() };
        let who = remap(&mut self.participants, &other.participants);
        let method = remap(&mut self.methods, &other.methods);
        let model = remap(&mut self.models, &other.models);
        for (&(part, var, m, k), g) in other.group_ids.iter().zip(other.groups) {
            let k = if k == POOLED { POOLED } else { model[k as usize] };
            let target = self.group((part, var, method[m as usize], k)) as usize;
            let target = &mut self.groups[target];
            target.values.extend(g.values);
            target.who.extend(g.who.iter().map(|&w| who[w as usize]));
        }
        for (key, rows) in other.model_rows {
            self.model_rows
                .entry(key)
                .or_default()
                .extend(rows.into_iter().map(|r| ModelRow {
                    value: r.value,
                    participant: who[r.participant as usize],
                    method: method[r.method as usize],
                    model: model[r.model as usize],
                }));
        }
        self.trials += other.trials;
        self.times_not_positive += other.times_not_positive;
        self.times_implausible += other.times_implausible;
        self.signed_tilts += other.signed_tilts;
        for (id, c) in other.counted.iter().enumerate() {
            let target = who[id] as usize;
            if target >= self.counted.len() {
                self.counted.resize(target + 1, [0; 4]);
            }
            for (t, x) in self.counted[target].iter_mut().zip(c) {
                *t += x;
            }
        }
    }

    /// The index of a group, made empty if new.
    fn group(&mut self, id: GroupId) -> u32 {
        if let Some(&g) = self.group_of.get(&id) {
            return g;
        }
        let g = self.groups.len() as u32;
        self.groups.push(Group::default());
        self.group_ids.push(id);
        self.group_of.insert(id, g);
        g
    }

    /// Every group with its key, in the report's order: by part, variable, method name
    /// and model name, the pooled groups (model none) first.
    fn keyed_groups(&self) -> Vec<(Key, &Group)> {
        let mut keyed: Vec<(Key, &Group)> = self
            .group_ids
            .iter()
            .zip(&self.groups)
            // A group emptied by `remove_participants` is as if never made.
            .filter(|(_, g)| !g.values.is_empty())
            .map(|(&(part, var, method, model), g)| {
                let model = (model != POOLED).then(|| self.models.name(model).to_string());
                ((part, var, self.methods.name(method).to_string(), model), g)
            })
            .collect();
        keyed.sort_by(|a, b| (a.0.3.is_some(), &a.0).cmp(&(b.0.3.is_some(), &b.0)));
        keyed
    }

    /// The statistics of everything added.
    pub fn report(&self, options: &Options) -> Result<Report, NoEstimate> {
        self.report_with(options, true)
    }

    fn report_with(&self, options: &Options, with_mixed: bool) -> Result<Report, NoEstimate> {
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
                        Part::ALL[*part].as_str(),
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
                omnibus.push(omnibus_test(Part::ALL[*part].as_str(), variable, groups, options.unit));
            }
        }
        let left_out = [
            (self.times_not_positive > 0).then_some(LeftOut {
                variable: "time_ms",
                values: self.times_not_positive,
                reason: "not positive: a completion time must be > 0 to be averaged on the log scale",
            }),
            (self.times_implausible > 0).then_some(LeftOut {
                variable: "time_ms",
                values: self.times_implausible,
                reason: "implausible: below 50 ms or above 30 minutes (quality::MIN_PLAUSIBLE_TIME_MS, MAX_PLAUSIBLE_TIME_MS)",
            }),
            (self.signed_tilts > 0).then_some(LeftOut {
                variable: "tilt_error_deg",
                values: self.signed_tilts,
                reason: SIGNED_TILT_NOT_SUMMARISED,
            }),
        ]
        .into_iter()
        .flatten()
        .collect();
        Ok(Report {
            unit: options.unit.name(),
            confidence: c,
            rate_interval: options.rate_interval.name(),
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
    fn mixed_models(&self, confidence: f64) -> Vec<MixedRow> {
        self.mixed_view(&self.model_rows).fit(confidence)
    }

    fn mixed_view<'a>(&'a self, rows: &'a BTreeMap<(usize, usize), Vec<ModelRow>>) -> MixedView<'a> {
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
    rows: BTreeMap<(usize, usize), Vec<ModelRow>>,
    method_rank: Vec<u32>,
    model_rank: Vec<u32>,
    participant_rank: Vec<u32>,
    method_names: Vec<String>,
    participants: usize,
    trials: u64,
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
struct MixedView<'a> {
    rows: &'a BTreeMap<(usize, usize), Vec<ModelRow>>,
    method_rank: Vec<u32>,
    model_rank: Vec<u32>,
    participant_rank: Vec<u32>,
    method_names: Vec<String>,
    participants: usize,
    trials: u64,
}

impl MixedView<'_> {
    fn fit(&self, confidence: f64) -> Vec<MixedRow> {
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
                part: Part::ALL[part].to_string(),
                variable: variable.name.to_string(),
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
const PARALLEL_FROM_TRIALS: u64 = 20_000;

/// What `diaphane analyze --format json` prints and the dashboard shows.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Report {
    /// `participant` or `trial`: what `n` counts and what the intervals and tests treat
    /// as independent observations.
    pub unit: &'static str,
    pub confidence: f64,
    pub rate_interval: &'static str,
    /// Trials analysed (practice and excluded participants left out).
    pub trials: u64,
    /// Values that were present but could not be used, with why.
    pub left_out: Vec<LeftOut>,
    pub summaries: Vec<Summary>,
    pub comparisons: Vec<ComparisonRow>,
    pub omnibus: Vec<OmnibusRow>,
    pub mixed: Vec<MixedRow>,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct LeftOut {
    pub variable: &'static str,
    pub values: u64,
    pub reason: &'static str,
}

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Summary {
    pub part: String,
    pub variable: String,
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
    pub part: String,
    pub variable: String,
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
    pub part: String,
    pub variable: String,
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
    pub part: String,
    pub variable: String,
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

fn interval_name(scale: Scale, options: &Options) -> &'static str {
    match (scale, options.unit) {
        (Scale::Mean, _) | (Scale::Rate, Unit::Participant) => "t",
        (Scale::LogMean, _) => "log-t",
        (Scale::Rate, Unit::Trial) => options.rate_interval.name(),
    }
}

/// A summary of `xs`, the group's observations in the report's unit.
fn summarise(k: &Key, g: &Group, xs: &[f64], participants: usize, options: &Options) -> Summary {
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
        part: Part::ALL[k.0].to_string(),
        variable: variable.name.to_string(),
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

fn compare(part: &str, variable: &Variable, a: (&str, &[f64]), b: (&str, &[f64]), c: f64, unit: Unit) -> ComparisonRow {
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
        part: part.to_string(),
        variable: variable.name.to_string(),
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

fn omnibus_test(part: &str, variable: &Variable, groups: &[(&str, &[f64])], unit: Unit) -> OmnibusRow {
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
        part: part.to_string(),
        variable: variable.name.to_string(),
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
    let variable = variable(&s.variable).ok_or_else(|| NoEstimate(format!("unknown variable {}", s.variable)))?;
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

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(participant: &str, method: &str, part: &str, var: &str, x: f64) -> Observation {
        let mut o = Observation {
            participant: participant.into(),
            method: method.into(),
            model: "bunny".into(),
            part: part.into(),
            ..Default::default()
        };
        o.values[VARIABLES.iter().position(|v| v.name == var).unwrap()] = Some(x);
        o
    }

    #[test]
    fn the_report_does_not_depend_on_how_participants_interleave() {
        // An export is in arrival order: participants interleave, each one's trials in
        // their session's order. Sorted by participant or interleaved, the same trials
        // give the same report, bit for bit, at both units, mixed models included.
        let mut seed = 7u64;
        let mut next = || {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64) / ((1u64 << 53) as f64)
        };
        let methods = ["classic", "ghosting", "labels-over", "opaque"];
        let models = ["adk", "adr1", "gramicidin"];
        let mut sessions: Vec<Vec<Observation>> = Vec::new();
        for p in 0..40 {
            let offset = 10.0 * next();
            let mut rows = Vec::new();
            for k in 0..18 {
                let (part, var, x) = match k % 3 {
                    0 => ("shape", "angle_error_deg", 20.0 + offset + 40.0 * next()),
                    1 => ("depth", "depth_error", f64::from(next() < 0.3)),
                    _ => ("shape", "time_ms", 900.0 + 3000.0 * next() + 100.0 * offset),
                };
                let mut o = obs(&format!("p{p}"), methods[p % 4], part, var, x);
                o.model = models[k % 3].into();
                rows.push(o);
            }
            sessions.push(rows);
        }
        let sorted: Vec<&Observation> = sessions.iter().flatten().collect();
        let mut interleaved = Vec::new();
        let mut at = vec![0usize; sessions.len()];
        while interleaved.len() < sorted.len() {
            let p = ((next() * sessions.len() as f64) as usize).min(sessions.len() - 1);
            if let Some(o) = sessions[p].get(at[p]) {
                interleaved.push(o);
                at[p] += 1;
            }
        }
        assert_ne!(sorted[1].participant, interleaved[1].participant);
        for unit in [Unit::Participant, Unit::Trial] {
            let report = |rows: &[&Observation]| {
                let mut d = Dataset::new(true);
                for o in rows {
                    d.add(o).unwrap();
                }
                d.report(&Options {
                    unit,
                    ..Options::default()
                })
                .unwrap()
            };
            let (a, b) = (report(&sorted), report(&interleaved));
            assert!(a.mixed.iter().any(|m| !m.effects.is_empty()), "{:?}", a.mixed);
            assert_eq!(
                serde_json::to_string(&a).unwrap(),
                serde_json::to_string(&b).unwrap(),
                "{unit:?}"
            );
        }
    }

    #[test]
    fn one_observation_gives_an_estimate_and_a_reason_not_nan() {
        let mut d = Dataset::new(false);
        d.add(&obs("1", "ghosting", "shape", "angle_error_deg", 12.5)).unwrap();
        let r = d.report(&Options::default()).unwrap();
        assert_eq!(r.summaries.len(), 1);
        let s = &r.summaries[0];
        assert_eq!((s.n, s.participants, s.estimate), (1, 1, Some(12.5)));
        assert_eq!((s.ci_low, s.ci_high, s.sd), (None, None, None));
        assert!(s.note.as_deref().unwrap().contains("n = 1"), "{s:?}");
        let json = serde_json::to_string(&r).unwrap();
        assert!(!json.contains("NaN") && json.contains("\"ci_low\":null"), "{json}");
        assert!(r.comparisons.is_empty() && r.omnibus.is_empty());
    }

    fn trial_level() -> Options {
        Options {
            unit: Unit::Trial,
            ..Default::default()
        }
    }

    #[test]
    fn rates_at_zero_and_one_are_exact_and_compared() {
        let mut d = Dataset::new(false);
        for i in 0..5 {
            d.add(&obs(&i.to_string(), "a", "depth", "depth_error", 0.0)).unwrap();
            d.add(&obs(&(i + 10).to_string(), "b", "depth", "depth_error", 1.0))
                .unwrap();
        }
        let r = d.report(&trial_level()).unwrap();
        assert_eq!(r.unit, "trial");
        let (a, b) = (&r.summaries[0], &r.summaries[1]);
        assert_eq!((a.estimate, a.ci_low), (Some(0.0), Some(0.0)));
        assert_eq!((b.estimate, b.ci_high), (Some(1.0), Some(1.0)));
        assert_eq!(a.interval, "adjusted-wald");
        let c = &r.comparisons[0];
        assert_eq!((c.a.as_str(), c.b.as_str(), c.test), ("a", "b", "newcombe"));
        assert_eq!(c.estimate, Some(-1.0));
        assert!(c.p.unwrap() < 0.01 && c.p_holm == c.p);
        assert_eq!(r.omnibus[0].test, "chi-square");
        assert!(r.omnibus[0].p.unwrap() < 0.01);
    }

    #[test]
    fn participant_level_takes_one_value_per_participant() {
        let mut d = Dataset::new(false);
        // Participant p1 (method a) has errors 0, 1, 1, 1: proportion 0.75; p2 has 0.25;
        // p3 and p4 (method b) have 0 and 1. Times: geometric means per participant.
        for (p, m, errors) in [("p1", "a", [0.0, 1.0, 1.0, 1.0]), ("p2", "a", [0.0, 0.0, 0.0, 1.0])] {
            for e in errors {
                d.add(&obs(p, m, "depth", "depth_error", e)).unwrap();
            }
        }
        for (p, e) in [("p3", 0.0), ("p4", 1.0)] {
            for _ in 0..4 {
                d.add(&obs(p, "b", "depth", "depth_error", e)).unwrap();
            }
        }
        for (p, times) in [("p1", [100.0, 400.0]), ("p2", [1000.0, 1000.0])] {
            for t in times {
                d.add(&obs(p, "a", "shape", "time_ms", t)).unwrap();
            }
        }
        let r = d.report(&Options::default()).unwrap();
        assert_eq!(r.unit, "participant");
        let find = |part: &str, var: &str, m: &str| {
            r.summaries
                .iter()
                .find(|s| s.part == part && s.variable == var && s.method == m)
                .unwrap()
        };
        let a = find("depth", "depth_error", "a");
        assert_eq!((a.n, a.participants, a.trials, a.interval), (2, 2, 8, "t"));
        assert_eq!(a.estimate, Some(0.5), "the mean of 0.75 and 0.25");
        // Proportions 0 and 1: the t interval of two values reaches far beyond [0, 1].
        let b = find("depth", "depth_error", "b");
        assert_eq!((b.ci_low, b.ci_high), (Some(0.0), Some(1.0)));
        assert!(b.note.as_deref().unwrap().contains("[0, 1]"), "{b:?}");
        let t = find("shape", "time_ms", "a");
        // Geometric means 200 and 1000; their geometric mean is √200000.
        assert!((t.estimate.unwrap() - 200_000f64.sqrt()).abs() < 1e-9, "{t:?}");
        assert_eq!(t.n, 2);
        let c = &r.comparisons[0];
        assert_eq!((c.test, c.n_a, c.n_b), ("welch", 2, 2));
        assert_eq!(r.omnibus[0].test, "welch-anova");
        // The same data at trial level count trials.
        let t = d.report(&trial_level()).unwrap();
        let a = t
            .summaries
            .iter()
            .find(|s| s.variable == "depth_error" && s.method == "a")
            .unwrap();
        assert_eq!((a.n, a.participants, a.interval), (8, 2, "adjusted-wald"));
    }

    #[test]
    fn holm_runs_over_the_pairs_of_each_variable() {
        let mut d = Dataset::new(false);
        let data = [
            ("a", [1.0, 2.0, 3.0, 4.0]),
            ("b", [2.0, 3.0, 4.0, 6.0]),
            ("c", [9.0, 8.0, 7.0, 9.5]),
        ];
        for (m, xs) in data {
            for (i, x) in xs.iter().enumerate() {
                d.add(&obs(&format!("{m}{i}"), m, "shape", "angle_error_deg", *x))
                    .unwrap();
                d.add(&obs(&format!("{m}{i}"), m, "shape", "time_ms", 1000.0 + 100.0 * x))
                    .unwrap();
            }
        }
        let r = d.report(&Options::default()).unwrap();
        let angle: Vec<&ComparisonRow> = r
            .comparisons
            .iter()
            .filter(|c| c.variable == "angle_error_deg")
            .collect();
        assert_eq!(angle.len(), 3);
        let p: Vec<f64> = angle.iter().map(|c| c.p.unwrap()).collect();
        let holm = stats::holm(&p);
        for (c, h) in angle.iter().zip(holm) {
            assert_eq!(c.p_holm, Some(h));
            assert!(c.hedges_g.is_some());
        }
        let time = r.comparisons.iter().find(|c| c.variable == "time_ms").unwrap();
        assert_eq!(time.test, "welch-log");
        assert!(time.estimate.unwrap() < 1.0, "a is faster than b: ratio below 1");
        assert_eq!(r.omnibus.len(), 2);
    }

    #[test]
    fn bad_values_are_refused_with_the_reason() {
        let mut d = Dataset::new(false);
        assert!(
            d.add(&obs("1", "a", "depth", "depth_error", 0.5))
                .unwrap_err()
                .0
                .contains("0 or 1")
        );
        assert!(
            d.add(&obs("1", "a", "shape", "angle_error_deg", f64::NAN))
                .unwrap_err()
                .0
                .contains("finite")
        );
        assert!(
            d.add(&obs("1", "a", "colour", "time_ms", 1.0))
                .unwrap_err()
                .0
                .contains("part")
        );
        assert_eq!(d.trials(), 0);
        // A time of 0 (stored before times had to be positive) is left out and said so.
        let mut o = obs("1", "a", "shape", "time_ms", 0.0);
        o.values[0] = Some(3.0);
        d.add(&o).unwrap();
        d.add(&obs("2", "a", "shape", "angle_error_deg", 3.0)).unwrap();
        let r = d.report(&Options::default()).unwrap();
        assert_eq!(r.left_out.len(), 1);
        assert_eq!((r.left_out[0].variable, r.left_out[0].values), ("time_ms", 1));
        assert_eq!(r.summaries.len(), 1, "no time summary from no usable time");
        assert!(
            r.summaries[0].note.as_deref().unwrap().contains("no width"),
            "{:?}",
            r.summaries[0]
        );
        assert!(
            Dataset::new(false)
                .report(&Options {
                    confidence: 1.0,
                    ..Default::default()
                })
                .is_err()
        );
    }

    #[test]
    fn csv_errors_say_where() {
        let e = read_csv("participant,method\n1,a\n".as_bytes(), false).err().unwrap();
        assert!(e.to_string().contains("\"part\""), "{e}");
        let e = read_csv("participant,method,part\n1,a,shape\n".as_bytes(), false)
            .err()
            .unwrap();
        assert!(matches!(e, CsvError::NoVariables), "{e}");
        let e = read_csv(
            "participant,method,part,time_ms\n1,a,shape,12\n2,a,shape,fast\n".as_bytes(),
            false,
        )
        .err()
        .unwrap();
        assert!(
            e.to_string().starts_with("line 3:") && e.to_string().contains("fast"),
            "{e}"
        );
        let e = read_csv("participant,method,part,time_ms\n1,a,shape,12,13\n".as_bytes(), false)
            .err()
            .unwrap();
        assert!(e.to_string().starts_with("line 2:"), "{e}");
        // A quoted field over two lines: the next record's line is still right.
        let e = read_csv(
            "participant,method,part,response,time_ms\r\n1,a,shape,\"two\r\nlines\",12\r\n2,a,shape,x,slow\r\n"
                .as_bytes(),
            false,
        )
        .err()
        .unwrap();
        assert!(e.to_string().starts_with("line 4:"), "{e}");
        let e = read_csv("participant,method,part,time_ms\n1,a,shape,NaN\n".as_bytes(), false)
            .err()
            .unwrap();
        assert!(e.to_string().contains("finite"), "{e}");
        assert!(read_csv("participant,method,part,time_ms\n".as_bytes(), true).is_err());
        // Practice and excluded rows are left out; by model adds per-model rows.
        let d = read_csv(
            "participant,method,model,part,practice,excluded,time_ms\n1,a,m,shape,1,0,500\n2,a,m,shape,0,1,600\n3,a,m,shape,0,0,700\n3,a,n,shape,0,0,800\n"
                .as_bytes(),
            true,
        )
        .unwrap();
        assert_eq!(d.trials(), 2);
        let r = d.report(&Options::default()).unwrap();
        assert_eq!(r.summaries.len(), 3);
        assert_eq!(r.summaries[0].model, None);
        assert_eq!(r.summaries[0].participants, 1);
        assert_eq!(r.summaries[1].model.as_deref(), Some("m"));
    }

    /// Times a person cannot have taken are left out of the time statistics and counted,
    /// at the bounds' edges: 1e-300 and 5e-324 ms (which made a method's geometric mean
    /// 4.2e-37 ms), 49 ms, and above 30 minutes; 50 ms and 30 minutes themselves count.
    #[test]
    fn implausible_times_are_left_out_and_counted() {
        let mut csv = String::from("participant,method,part,time_ms\n");
        for (i, t) in ["1e-300", "5e-324", "49", "50", "1800000", "1800000.5", "2000", "3000"]
            .iter()
            .enumerate()
        {
            csv.push_str(&format!("p{i},a,shape,{t}\n"));
        }
        let r = read_csv(csv.as_bytes(), false)
            .unwrap()
            .report(&Options::default())
            .unwrap();
        let implausible: Vec<u64> = r
            .left_out
            .iter()
            .filter(|l| l.reason.starts_with("implausible"))
            .map(|l| l.values)
            .collect();
        assert_eq!(implausible, [4]);
        let time = r.summaries.iter().find(|s| s.variable == "time_ms").unwrap();
        assert_eq!(time.participants, 4, "50 ms, 30 min, 2 s and 3 s");
        let mean = time.estimate.unwrap();
        assert!(mean > 50.0 && mean.is_finite(), "{mean}");
    }

    #[test]
    fn planner_counts_participants() {
        let s = Summary {
            part: "shape".into(),
            variable: "angle_error_deg".into(),
            method: "a".into(),
            model: None,
            n: 40,
            participants: 4,
            trials: 40,
            estimate: Some(20.0),
            sd: Some(10.0),
            ci_low: None,
            ci_high: None,
            interval: "t",
            note: None,
        };
        // Trial level: the trials needed, divided by the trials per participant.
        let trials = stats::participants_for_mean(10.0, 2.0, 0.95).unwrap();
        assert_eq!(
            participants_needed(&s, Unit::Trial, 2.0, 0.95).unwrap(),
            trials.div_ceil(10)
        );
        let rate = Summary {
            variable: "depth_error".into(),
            sd: None,
            estimate: Some(0.0),
            ..s.clone()
        };
        let trials = stats::participants_for_rate(0.0, 0.05, 0.95).unwrap();
        assert_eq!(
            participants_needed(&rate, Unit::Trial, 0.05, 0.95).unwrap(),
            trials.div_ceil(10)
        );
        // Participant level: the SD is of participants' values, the count is direct.
        let p = Summary { n: 4, ..s.clone() };
        assert_eq!(
            participants_needed(&p, Unit::Participant, 2.0, 0.95).unwrap(),
            stats::participants_for_mean(10.0, 2.0, 0.95).unwrap()
        );
        let p_rate = Summary {
            variable: "depth_error".into(),
            sd: Some(0.2),
            n: 4,
            ..s.clone()
        };
        assert_eq!(
            participants_needed(&p_rate, Unit::Participant, 0.05, 0.95).unwrap(),
            stats::participants_for_mean(0.2, 0.05, 0.95).unwrap()
        );
        let p_time = Summary {
            variable: "time_ms".into(),
            sd: Some(0.3),
            n: 4,
            ..s.clone()
        };
        assert_eq!(
            participants_needed(&p_time, Unit::Participant, 0.1, 0.95).unwrap(),
            stats::participants_for_mean(0.3, 1.1f64.ln(), 0.95).unwrap()
        );
        // One participant has no SD: no plan, and a reason.
        let one = Summary {
            n: 1,
            participants: 1,
            sd: None,
            ..s.clone()
        };
        assert!(
            participants_needed(&one, Unit::Participant, 2.0, 0.95)
                .unwrap_err()
                .0
                .contains("SD")
        );
        let none = Summary {
            n: 0,
            participants: 0,
            ..s
        };
        assert!(participants_needed(&none, Unit::Participant, 2.0, 0.95).is_err());
    }
}
