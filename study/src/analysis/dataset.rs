//! The dataset side: observations checked and interned, grouped by part × variable ×
//! method (× model), participants removed or merged.

use super::*;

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

impl Observation {
    /// A trial of `participant` in `method` on `model`, in `part`, with the one value
    /// `x` of `var`.
    pub fn one(participant: &str, method: &str, model: &str, part: &str, var: Var, x: f64) -> Observation {
        let mut o = Observation {
            participant: participant.into(),
            method: method.into(),
            model: model.into(),
            part: part.into(),
            ..Default::default()
        };
        o.values[var.index()] = Some(x);
        o
    }
}

/// (part index, variable index, method, model or none for all models): a group as the
/// report names it.
pub(crate) type Key = (usize, usize, String, Option<String>);

/// A group by interned ids: (part, variable, method, model or [`POOLED`]).
pub(crate) type GroupId = (usize, usize, u32, u32);

/// The model slot of a group that pools every model.
pub(crate) const POOLED: u32 = u32::MAX;

/// A map with rustc's FxHash: the dataset hashes a few small ids or a short name per
/// trial, where SipHash's resistance to chosen keys buys nothing (the keys are the
/// analyst's own file) and costs a third of the reading time. Maps are only looked up,
/// never iterated, so the hash's order never shows.
pub(crate) type FastMap<K, V> = rustc_hash::FxHashMap<K, V>;

/// Names by id, ids in order of first appearance.
#[derive(Default)]
pub(crate) struct Interner {
    pub(crate) names: Vec<String>,
    pub(crate) ids: FastMap<String, u32>,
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

    pub(crate) fn len(&self) -> usize {
        self.names.len()
    }

    pub(crate) fn name(&self, id: u32) -> &str {
        &self.names[id as usize]
    }

    /// Each id's rank in name order (the report's order of methods and models).
    pub(crate) fn ranks(&self) -> Vec<u32> {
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
pub(crate) struct Group {
    pub(crate) values: Vec<f64>,
    /// Interned participant of each value.
    pub(crate) who: Vec<u32>,
}

impl Group {
    /// Participants with at least one value (`participants`: how many there are in all).
    pub(crate) fn participants(&self, participants: usize) -> usize {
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
    pub(crate) fn per_participant(&self, scale: Scale, rank: &[u32]) -> Vec<f64> {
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
    pub(crate) fn in_participant_order(&self, rank: &[u32]) -> Vec<f64> {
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
pub(crate) type ModelRow = crate::mixed::Observation;

/// The groups one (part, method, model) feeds, per variable (`u32::MAX`: not made yet):
/// looked up once per trial instead of once per value.
#[derive(Clone, Copy)]
pub(crate) struct Cell {
    pub(crate) pooled: [u32; VARIABLES.len()],
    pub(crate) per_model: [u32; VARIABLES.len()],
}

/// Observations gathered into groups, ready to summarise.
pub struct Dataset {
    pub(crate) by_model: bool,
    pub(crate) groups: Vec<Group>,
    pub(crate) group_ids: Vec<GroupId>,
    pub(crate) group_of: FastMap<GroupId, u32>,
    pub(crate) cells: FastMap<(usize, u32, u32), Cell>,
    pub(crate) participants: Interner,
    pub(crate) methods: Interner,
    pub(crate) models: Interner,
    /// Per (part, continuous variable): every trial, for the mixed model.
    pub(crate) model_rows: BTreeMap<(usize, usize), Vec<ModelRow>>,
    pub(crate) trials: u64,
    /// Completion times that cannot be on the log scale (≤ 0: only possible in data
    /// stored before times were required to be positive), left out and reported.
    pub(crate) times_not_positive: u64,
    /// Times a person cannot have taken (`quality::plausible_time_ms`): left out too.
    pub(crate) times_implausible: u64,
    /// Signed tilt errors: read, not summarised ([`SIGNED_TILT_NOT_SUMMARISED`]).
    pub(crate) signed_tilts: u64,
    /// Per interned participant: [trials, times not positive, times implausible, signed
    /// tilts], so that [`Dataset::remove_participants`] takes back exactly what each
    /// one added.
    pub(crate) counted: Vec<[u64; 4]>,
}

/// Refuses values the variables cannot take: anything not finite, a rate that is not 0
/// or 1, an angle outside its [`domain`].
pub(crate) fn check_values(values: &[Option<f64>; VARIABLES.len()]) -> Result<(), BadObservation> {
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
    pub(crate) fn add_ids(
        &mut self,
        part: usize,
        who: u32,
        method: u32,
        model: u32,
        values: &[Option<f64>; VARIABLES.len()],
    ) {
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
    pub(crate) fn append(&mut self, other: Dataset) {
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
    pub(crate) fn group(&mut self, id: GroupId) -> u32 {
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
    pub(crate) fn keyed_groups(&self) -> Vec<(Key, &Group)> {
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
}
