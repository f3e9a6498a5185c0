//! The linear mixed model of a between-subject study with repeated trials:
//! `value ~ method + model + (1 | participant)`, fitted by REML, with Wald z intervals
//! for the method effects, as statsmodels' `MixedLM` reports them.
//!
//! With one random intercept the model has a single variance ratio γ = σ²_participant /
//! σ²_residual to optimise. For a given γ every participant's block of the covariance is
//! `σ² (I + γ 1 1ᵀ)`, whose inverse is `I − γ / (1 + γ n_i) 1 1ᵀ` (Sherman–Morrison) and
//! whose log-determinant is `ln(1 + γ n_i)`, so the REML criterion profiled over β and σ²
//! costs one small dense solve per γ:
//!
//! ```text
//! A(γ) = Σ_i X_iᵀX_i − c_i s_i s_iᵀ,   b(γ) = Σ_i X_iᵀy_i − c_i s_i t_i,   c_i = γ / (1 + γ n_i)
//! β̂ = A⁻¹ b,   σ̂² = (yᵀH⁻¹y − bᵀβ̂) / (N − p)
//! −2 ℓ_R(γ) = (N − p) ln σ̂² + Σ_i ln(1 + γ n_i) + ln det A(γ)   (+ constants)
//! ```
//!
//! with `s_i` the column sums of participant i's rows of X and `t_i` the sum of its
//! values. γ is searched on a log grid, refined by golden sections, and compared with
//! the boundary γ = 0 (no participant variance), where REML may put its maximum. The
//! standard errors are those statsmodels reports: the fixed-effect block of the inverse
//! observed information in (β, γ), whose cross terms need only each participant's
//! summed residual ([`Problem::fixed_effects_covariance`]).

use crate::stats::{NoEstimate, Stat, z_quantile};

/// One observation: its value, its participant, its method and its model (each an index
/// into the caller's lists of names; [`fit`] takes the method and model indices as their
/// order, [`fit_ranked`] maps them through its rank tables first).
#[derive(Clone, Copy, Debug)]
pub struct Observation {
    pub value: f64,
    pub participant: u32,
    pub method: u32,
    pub model: u32,
}

/// A method's effect against the reference method.
#[derive(Clone, Debug, PartialEq)]
pub struct Effect {
    /// The method's rank: its index as in the observations for [`fit`], its rank in
    /// `method_rank` for [`fit_ranked`].
    pub method: u32,
    pub estimate: f64,
    pub se: f64,
    pub ci_low: f64,
    pub ci_high: f64,
    pub p: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// The reference level: the lowest method rank present (the index itself for
    /// [`fit`]).
    pub reference: u32,
    /// One per other method present, in index order.
    pub effects: Vec<Effect>,
    pub participant_sd: f64,
    pub residual_sd: f64,
    pub n_trials: usize,
    pub n_participants: usize,
}

/// The smallest and largest ln γ searched; below the grid the boundary γ = 0 stands for
/// it (a participant variance a 10⁻⁹ of the residual's is none for any report).
const LN_GAMMA: (f64, f64) = (-20.0, 20.0);
const GRID: usize = 81;
const GOLDEN_STEPS: usize = 100;

/// Per participant: the rows' count, the column sums of X and the sum of the values;
/// and, for Xᵀy and yᵀy, the sums of the values in each column and of their squares.
/// (Summed per participant first and then over participants in rank order, the totals
/// do not depend on how participants' rows interleave in the input.)
struct Cluster {
    n: f64,
    s: Vec<f64>,
    t: f64,
    sy: Vec<f64>,
    yy: f64,
}

/// Participants whose rows have the same count and column sums (in a balanced design,
/// every participant of a method): the criterion needs only their number and the sums of
/// their values and squared values, so [`Problem::evaluate`] costs one term per pattern
/// rather than one per participant.
struct Pattern {
    n: f64,
    s: Vec<f64>,
    count: f64,
    t: f64,
    tt: f64,
}

struct Problem {
    p: usize,
    n: usize,
    xtx: Vec<f64>,
    xty: Vec<f64>,
    yty: f64,
    clusters: Vec<Cluster>,
    patterns: Vec<Pattern>,
}

/// The profiled REML criterion at γ (larger is better), with β̂, σ̂² and A(γ)⁻¹.
struct Evaluation {
    criterion: f64,
    beta: Vec<f64>,
    sigma2: f64,
    a: Vec<f64>,
    a_inverse: Vec<f64>,
}

impl Problem {
    fn evaluate(&self, gamma: f64) -> Option<Evaluation> {
        let p = self.p;
        let mut a = self.xtx.clone();
        let mut b = self.xty.clone();
        let mut yhy = self.yty;
        let mut logdet_h = 0.0;
        for c in &self.patterns {
            let ci = gamma / (1.0 + gamma * c.n);
            for r in 0..p {
                b[r] -= ci * c.s[r] * c.t;
                for k in 0..p {
                    a[r * p + k] -= ci * c.count * c.s[r] * c.s[k];
                }
            }
            yhy -= ci * c.tt;
            logdet_h += c.count * (gamma * c.n).ln_1p();
        }
        let l = cholesky(&a, p)?;
        let beta = solve(&l, p, &b);
        let rss = yhy - b.iter().zip(&beta).map(|(x, y)| x * y).sum::<f64>();
        let dof = (self.n - p) as f64;
        let sigma2 = rss / dof;
        if !(sigma2 > 0.0 && sigma2.is_finite()) {
            return None;
        }
        let logdet_a: f64 = (0..p).map(|i| 2.0 * l[i * p + i].ln()).sum();
        let criterion = -0.5 * (dof * sigma2.ln() + logdet_h + logdet_a);
        let mut a_inverse = vec![0.0; p * p];
        for k in 0..p {
            let mut e = vec![0.0; p];
            e[k] = 1.0;
            let col = solve(&l, p, &e);
            for r in 0..p {
                a_inverse[r * p + k] = col[r];
            }
        }
        criterion.is_finite().then_some(Evaluation {
            criterion,
            beta,
            sigma2,
            a,
            a_inverse,
        })
    }
}

impl Problem {
    /// The covariance of the fixed effects as statsmodels' `MixedLM` reports it: the
    /// fixed-effect block of the inverse of the observed information of the REML
    /// criterion in (β, γ) — not profiled over β —
    ///
    /// ```text
    /// ℓ(β, γ) = −½ [(N − p) ln Q + Σ ln(1 + γ n_i) + ln det A(γ)],   Q = (y − Xβ)ᵀ H⁻¹ (y − Xβ)
    /// ```
    ///
    /// at the optimum. In a balanced design the β–γ cross terms vanish and this is
    /// σ̂² A⁻¹; in an unbalanced one they widen the intervals slightly. On the boundary
    /// (γ = 0) the information in γ is not defined, and σ̂² A⁻¹ is used.
    fn fixed_effects_covariance(&self, gamma: f64, e: &Evaluation) -> Vec<f64> {
        let p = self.p;
        let plain: Vec<f64> = e.a_inverse.iter().map(|x| x * e.sigma2).collect();
        if gamma <= 0.0 {
            return plain;
        }
        let f = (self.n - p) as f64;
        let q = e.sigma2 * f;
        // Per participant: w = 1 / (1 + γ n), the summed residual t − sᵀβ.
        let mut h_bg = vec![0.0; p];
        let (mut q_g, mut q_gg, mut logdet_h_gg) = (0.0, 0.0, 0.0);
        let mut a1 = vec![0.0; p * p];
        let mut a2 = vec![0.0; p * p];
        for c in &self.clusters {
            let w = 1.0 / (1.0 + gamma * c.n);
            let r = c.t - c.s.iter().zip(&e.beta).map(|(s, b)| s * b).sum::<f64>();
            for k in 0..p {
                h_bg[k] += c.s[k] * r * w * w;
            }
            q_g -= r * r * w * w;
            q_gg += 2.0 * c.n * r * r * w * w * w;
            logdet_h_gg -= c.n * c.n * w * w;
            for i in 0..p {
                for j in 0..p {
                    let ss = c.s[i] * c.s[j];
                    a1[i * p + j] -= w * w * ss;
                    a2[i * p + j] += 2.0 * c.n * w * w * w * ss;
                }
            }
        }
        let product = |x: &[f64], y: &[f64]| -> Vec<f64> {
            let mut out = vec![0.0; p * p];
            for i in 0..p {
                for k in 0..p {
                    let xik = x[i * p + k];
                    for j in 0..p {
                        out[i * p + j] += xik * y[k * p + j];
                    }
                }
            }
            out
        };
        let trace = |x: &[f64]| (0..p).map(|i| x[i * p + i]).sum::<f64>();
        let ai_a1 = product(&e.a_inverse, &a1);
        let logdet_a_gg = trace(&product(&e.a_inverse, &a2)) - trace(&product(&ai_a1, &ai_a1));
        // The information −∂²ℓ, (p + 1) × (p + 1): β first, then γ.
        let m = p + 1;
        let mut info = vec![0.0; m * m];
        for i in 0..p {
            for j in 0..p {
                info[i * m + j] = e.a[i * p + j] / e.sigma2;
            }
            info[i * m + p] = h_bg[i] / e.sigma2;
            info[p * m + i] = h_bg[i] / e.sigma2;
        }
        info[p * m + p] = 0.5 * f * (q_gg / q - q_g * q_g / (q * q)) + 0.5 * logdet_h_gg + 0.5 * logdet_a_gg;
        match cholesky(&info, m) {
            Some(l) => {
                let mut cov = vec![0.0; p * p];
                for k in 0..p {
                    let mut unit = vec![0.0; m];
                    unit[k] = 1.0;
                    let col = solve(&l, m, &unit);
                    for i in 0..p {
                        cov[i * p + k] = col[i];
                    }
                }
                cov
            }
            // Not a maximum in γ to numerical precision: the plain covariance.
            None => plain,
        }
    }
}

/// Lower-triangular L with L Lᵀ = a (row-major p × p); None unless positive definite.
fn cholesky(a: &[f64], p: usize) -> Option<Vec<f64>> {
    let mut l = vec![0.0; p * p];
    for i in 0..p {
        for j in 0..=i {
            let mut sum = a[i * p + j];
            for k in 0..j {
                sum -= l[i * p + k] * l[j * p + k];
            }
            if i == j {
                // Relative to the diagonal: a column that is (almost) a combination of
                // the others is confounded, not estimable.
                if !(sum > 1e-10 * a[i * p + i].abs().max(1e-300)) {
                    return None;
                }
                l[i * p + i] = sum.sqrt();
            } else {
                l[i * p + j] = sum / l[j * p + j];
            }
        }
    }
    Some(l)
}

/// Solves L Lᵀ x = b.
fn solve(l: &[f64], p: usize, b: &[f64]) -> Vec<f64> {
    let mut y = vec![0.0; p];
    for i in 0..p {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * p + k] * y[k];
        }
        y[i] = s / l[i * p + i];
    }
    let mut x = vec![0.0; p];
    for i in (0..p).rev() {
        let mut s = y[i];
        for k in i + 1..p {
            s -= l[k * p + i] * x[k];
        }
        x[i] = s / l[i * p + i];
    }
    x
}

/// Fits the model to `data` at confidence `confidence` (for the intervals).
///
/// The design matrix is an intercept, one column per method after the reference (the
/// lowest method index present) and one per model after the lowest model present:
/// treatment coding, as statsmodels' formula `y ~ C(method) + C(model)` builds it.
pub fn fit(data: &[Observation], confidence: f64) -> Stat<Fit> {
    let identity =
        |level: fn(&Observation) -> u32| -> Vec<u32> { (0..=data.iter().map(level).max().unwrap_or(0)).collect() };
    fit_ranked(
        data,
        &Ranks {
            method: &identity(|o| o.method),
            model: &identity(|o| o.model),
            participant: &identity(|o| o.participant),
        },
        confidence,
    )
}

/// Each interned index's rank, per factor: the order a fit uses, whatever order the
/// caller's ids were made in. Methods and models rank as levels (the lowest rank
/// present is the reference); participants rank as the order their sums are added in,
/// so that the same rows give the same fit, bit for bit, however the participants'
/// rows interleave (each participant's own rows in the same order).
pub struct Ranks<'a> {
    pub method: &'a [u32],
    pub model: &'a [u32],
    /// A permutation of the participant indices present (each index below its length).
    pub participant: &'a [u32],
}

/// [`fit`] of `data` whose method and model indices are first mapped through
/// `method_rank` and `model_rank` (each index must have a rank): the caller's rows as
/// they are, without a copy of them in another numbering; the fit's `reference` and each
/// effect's `method` are ranks, not the rows' indices. (The analysis interns names
/// in the order it first sees them and ranks them by name only at the end; a million
/// trials' rows copied once per fit were 72 MB.)
pub fn fit_ranked(data: &[Observation], ranks: &Ranks<'_>, confidence: f64) -> Stat<Fit> {
    let (method_rank, model_rank) = (ranks.method, ranks.model);
    if let Some(o) = data.iter().find(|o| !o.value.is_finite()) {
        return Err(NoEstimate(format!("a value is not a finite number ({})", o.value)));
    }
    let method_of = |o: &Observation| method_rank[o.method as usize];
    let model_of = |o: &Observation| model_rank[o.model as usize];
    // The levels present, in index order (a bitmap: the indices are small and dense).
    let levels = |f: &dyn Fn(&Observation) -> u32| -> Vec<u32> {
        let mut present: Vec<bool> = Vec::new();
        for o in data {
            let i = f(o) as usize;
            if i >= present.len() {
                present.resize(i + 1, false);
            }
            present[i] = true;
        }
        (0..present.len() as u32).filter(|&i| present[i as usize]).collect()
    };
    let methods = levels(&method_of);
    let models = levels(&model_of);
    if methods.len() < 2 {
        return Err(NoEstimate("the mixed model needs at least two methods".into()));
    }
    // Column of each level by its index (none for the reference levels), and each
    // participant's cluster by its index: dense, since the indices are the caller's
    // interned ids.
    let column = |levels: &[u32], first: usize| -> Vec<Option<usize>> {
        let mut col = vec![None; levels.last().map_or(0, |&l| l as usize + 1)];
        for (i, &l) in levels.iter().enumerate().skip(1) {
            col[l as usize] = Some(first + i - 1);
        }
        col
    };
    let method_col = column(&methods, 1);
    let model_col = column(&models, methods.len());
    let p = methods.len() + models.len() - 1;
    let n = data.len();
    if n <= p {
        return Err(NoEstimate(format!(
            "{n} trials cannot fit {p} fixed effects and a residual variance"
        )));
    }
    let mut xtx = vec![0.0; p * p];
    let mut clusters: Vec<Option<Cluster>> = Vec::new();
    let mut row = vec![0usize; 3];
    for o in data {
        row.clear();
        row.push(0);
        if let Some(c) = method_col[method_of(o) as usize] {
            row.push(c);
        }
        if let Some(c) = model_col[model_of(o) as usize] {
            row.push(c);
        }
        // Counts: whole numbers, exact in any order.
        for &r in &row {
            for &k in &row {
                xtx[r * p + k] += 1.0;
            }
        }
        let who = o.participant as usize;
        if who >= clusters.len() {
            clusters.resize_with(who + 1, || None);
        }
        let c = clusters[who].get_or_insert_with(|| Cluster {
            n: 0.0,
            s: vec![0.0; p],
            t: 0.0,
            sy: vec![0.0; p],
            yy: 0.0,
        });
        c.n += 1.0;
        c.t += o.value;
        c.yy += o.value * o.value;
        for &r in &row {
            c.s[r] += 1.0;
            c.sy[r] += o.value;
        }
    }
    // In participant rank order: every later sum over participants is then independent
    // of the order the rows came in.
    let mut ranked: Vec<Option<Cluster>> = Vec::new();
    for (who, c) in clusters.into_iter().enumerate() {
        let Some(c) = c else { continue };
        let r = ranks.participant[who] as usize;
        if r >= ranked.len() {
            ranked.resize_with(r + 1, || None);
        }
        ranked[r] = Some(c);
    }
    let clusters: Vec<Cluster> = ranked.into_iter().flatten().collect();
    let mut xty = vec![0.0; p];
    let mut yty = 0.0;
    for c in &clusters {
        for (total, part) in xty.iter_mut().zip(&c.sy) {
            *total += part;
        }
        yty += c.yy;
    }
    let n_participants = clusters.len();
    let mut patterns: Vec<Pattern> = Vec::new();
    let mut pattern_of: std::collections::HashMap<Vec<u64>, usize> = std::collections::HashMap::new();
    for c in &clusters {
        // Counts: whole numbers, exact in f64, so equal patterns have equal bits.
        let key: Vec<u64> = std::iter::once(c.n)
            .chain(c.s.iter().copied())
            .map(f64::to_bits)
            .collect();
        let i = *pattern_of.entry(key).or_insert_with(|| {
            patterns.push(Pattern {
                n: c.n,
                s: c.s.clone(),
                count: 0.0,
                t: 0.0,
                tt: 0.0,
            });
            patterns.len() - 1
        });
        let pattern = &mut patterns[i];
        pattern.count += 1.0;
        pattern.t += c.t;
        pattern.tt += c.t * c.t;
    }
    let problem = Problem {
        p,
        n,
        xtx,
        xty,
        yty,
        clusters,
        patterns,
    };
    let Some(boundary) = problem.evaluate(0.0) else {
        return Err(NoEstimate(
            "the fixed effects are not estimable: a method or model is confounded with another, or the values do not vary"
                .into(),
        ));
    };
    // The REML criterion over ln γ: a grid, then golden sections around its best point.
    let at = |t: f64| {
        problem
            .evaluate(t.exp())
            .map(|e| e.criterion)
            .unwrap_or(f64::NEG_INFINITY)
    };
    let step = (LN_GAMMA.1 - LN_GAMMA.0) / (GRID - 1) as f64;
    let grid: Vec<f64> = (0..GRID).map(|i| at(LN_GAMMA.0 + step * i as f64)).collect();
    let best = (0..GRID).max_by(|&i, &j| grid[i].total_cmp(&grid[j])).expect("a grid");
    let (mut lo, mut hi) = (
        LN_GAMMA.0 + step * best.saturating_sub(1) as f64,
        LN_GAMMA.0 + step * (best + 1).min(GRID - 1) as f64,
    );
    let phi = (5f64.sqrt() - 1.0) / 2.0;
    let (mut x1, mut x2) = (hi - phi * (hi - lo), lo + phi * (hi - lo));
    let (mut f1, mut f2) = (at(x1), at(x2));
    for _ in 0..GOLDEN_STEPS {
        if f1 < f2 {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + phi * (hi - lo);
            f2 = at(x2);
        } else {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - phi * (hi - lo);
            f1 = at(x1);
        }
    }
    let interior = problem.evaluate(((lo + hi) / 2.0).exp());
    let (gamma, e) = match interior {
        Some(e) if e.criterion > boundary.criterion => (((lo + hi) / 2.0).exp(), e),
        _ => (0.0, boundary),
    };
    let cov = problem.fixed_effects_covariance(gamma, &e);
    let z = z_quantile(0.5 + confidence / 2.0);
    let normal = statrs::distribution::Normal::new(0.0, 1.0).expect("the standard normal");
    let effects = methods
        .iter()
        .skip(1)
        .map(|&m| {
            let c = method_col[m as usize].expect("every method but the reference has a column");
            let estimate = e.beta[c];
            let se = cov[c * p + c].max(0.0).sqrt();
            let p_value = if se > 0.0 {
                use statrs::distribution::ContinuousCDF;
                (2.0 * normal.cdf(-(estimate / se).abs())).clamp(0.0, 1.0)
            } else {
                1.0
            };
            Effect {
                method: m,
                estimate,
                se,
                ci_low: estimate - z * se,
                ci_high: estimate + z * se,
                p: p_value,
            }
        })
        .collect();
    Ok(Fit {
        reference: methods[0],
        effects,
        participant_sd: (gamma * e.sigma2).sqrt(),
        residual_sd: e.sigma2.sqrt(),
        n_trials: n,
        n_participants,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(value: f64, participant: u32, method: u32, model: u32) -> Observation {
        Observation {
            value,
            participant,
            method,
            model,
        }
    }

    /// A small deterministic pseudo-random stream for the tests' data.
    fn noise(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn a_balanced_design_recovers_the_method_effect_exactly_when_there_is_no_noise() {
        // value = 10 + 3·method + 2·model + participant offset: no residual at all would
        // make σ² zero, so a tiny alternating residual keeps it positive.
        let mut data = Vec::new();
        for pid in 0..12u32 {
            let method = pid % 3;
            let offset = [1.5, -2.0, 0.5, 0.0][(pid / 3) as usize];
            for model in 0..2u32 {
                for k in 0..4 {
                    let tiny = if k % 2 == 0 { 1e-3 } else { -1e-3 };
                    data.push(obs(
                        10.0 + 3.0 * method as f64 + 2.0 * model as f64 + offset + tiny,
                        pid,
                        method,
                        model,
                    ));
                }
            }
        }
        let f = fit(&data, 0.95).unwrap();
        assert_eq!(f.reference, 0);
        assert_eq!(f.effects.len(), 2);
        assert!((f.effects[0].estimate - 3.0).abs() < 1e-6, "{:?}", f.effects);
        assert!((f.effects[1].estimate - 6.0).abs() < 1e-6);
        // The participant offsets (SD ≈ 1.5) dominate the tiny residual.
        assert!(f.participant_sd > 1.0 && f.residual_sd < 2e-3, "{f:?}");
        assert_eq!((f.n_trials, f.n_participants), (96, 12));
    }

    #[test]
    fn ranked_rows_fit_as_the_same_rows_renumbered() {
        // Interned ids in first-seen order, ranked by name only later: fitting the rows
        // through the ranks must be the fit of the rows renumbered, bit for bit.
        let mut seed = 11;
        let mut data = Vec::new();
        for pid in 0..18u32 {
            for model in 0..3u32 {
                for _ in 0..4 {
                    let v = 4.0 + (pid % 3) as f64 + 0.5 * model as f64 + noise(&mut seed);
                    data.push(obs(v, pid, pid % 3, model));
                }
            }
        }
        let (method_rank, model_rank) = ([2u32, 0, 1], [1u32, 2, 0]);
        let renumbered: Vec<Observation> = data
            .iter()
            .map(|o| {
                obs(
                    o.value,
                    o.participant,
                    method_rank[o.method as usize],
                    model_rank[o.model as usize],
                )
            })
            .collect();
        let participant_rank: Vec<u32> = (0..18).collect();
        let through_ranks = fit_ranked(
            &data,
            &Ranks {
                method: &method_rank,
                model: &model_rank,
                participant: &participant_rank,
            },
            0.95,
        )
        .unwrap();
        assert_eq!(through_ranks, fit(&renumbered, 0.95).unwrap());
        // The reference is the lowest rank present (rank 0: the rows' method 1).
        assert_eq!(through_ranks.reference, 0);
        assert_ne!(through_ranks, fit(&data, 0.95).unwrap());
    }

    #[test]
    fn the_fit_does_not_depend_on_how_participants_rows_interleave() {
        // An export lists trials as they arrived: participants interleave, each one's
        // rows in their own order. Any such interleaving is the same fit, bit for bit.
        let mut seed = 5;
        let mut by_participant: Vec<Vec<Observation>> = Vec::new();
        for pid in 0..24u32 {
            let offset = 3.0 * noise(&mut seed);
            let rows = (0..12u32)
                .map(|k| {
                    obs(
                        20.0 + offset + (pid % 4) as f64 + 0.7 * (k % 3) as f64 + noise(&mut seed),
                        pid,
                        pid % 4,
                        k % 3,
                    )
                })
                .collect();
            by_participant.push(rows);
        }
        let sorted: Vec<Observation> = by_participant.iter().flatten().copied().collect();
        let mut interleaved = Vec::new();
        let mut next = vec![0usize; by_participant.len()];
        while interleaved.len() < sorted.len() {
            // A seeded participant whose next row comes now.
            let pid = (((noise(&mut seed) + 0.5) * by_participant.len() as f64) as usize).min(by_participant.len() - 1);
            if let Some(o) = by_participant[pid].get(next[pid]) {
                interleaved.push(*o);
                next[pid] += 1;
            }
        }
        let who = |rows: &[Observation]| rows.iter().map(|o| o.participant).collect::<Vec<_>>();
        assert_ne!(who(&sorted), who(&interleaved), "the rows interleave");
        assert_eq!(fit(&sorted, 0.95).unwrap(), fit(&interleaved, 0.95).unwrap());
    }

    #[test]
    fn no_participant_variance_lies_on_the_boundary_and_equals_least_squares() {
        // Participants differ by nothing but noise: the REML maximum is at γ = 0, where
        // the fit is ordinary least squares.
        let mut seed = 7;
        let mut data = Vec::new();
        for pid in 0..20u32 {
            for model in 0..3u32 {
                for _ in 0..5 {
                    data.push(obs(5.0 + (pid % 2) as f64 + noise(&mut seed), pid, pid % 2, model));
                }
            }
        }
        let f = fit(&data, 0.95).unwrap();
        assert!(f.participant_sd < 0.05, "{f:?}");
        // OLS of a balanced design: the effect is the difference of the method means.
        let mean = |m: u32| {
            let v: Vec<f64> = data.iter().filter(|o| o.method == m).map(|o| o.value).collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        assert!((f.effects[0].estimate - (mean(1) - mean(0))).abs() < 1e-3);
        assert!(f.effects[0].p < 1e-6);
    }

    #[test]
    fn degenerate_inputs_are_refused_with_a_reason() {
        let one_method: Vec<Observation> = (0..10).map(|i| obs(i as f64, i, 0, 0)).collect();
        assert!(fit(&one_method, 0.95).unwrap_err().0.contains("two methods"));
        let tiny = vec![obs(1.0, 0, 0, 0), obs(2.0, 1, 1, 0)];
        assert!(fit(&tiny, 0.95).unwrap_err().0.contains("cannot fit"));
        let mut nan = one_method.clone();
        nan.push(obs(f64::NAN, 99, 1, 0));
        assert!(fit(&nan, 0.95).unwrap_err().0.contains("finite"));
        // A model seen only under one method is confounded with it.
        let mut confounded = Vec::new();
        for pid in 0..8u32 {
            let m = pid % 2;
            for k in 0..3 {
                confounded.push(obs(k as f64 + m as f64, pid, m, m));
            }
        }
        assert!(fit(&confounded, 0.95).unwrap_err().0.contains("confounded"));
        // Values that do not vary: no residual variance.
        let constant: Vec<Observation> = (0..12).map(|i| obs(4.0, i, i % 2, 0)).collect();
        assert!(fit(&constant, 0.95).is_err());
    }

    #[test]
    fn cholesky_solves_and_refuses_what_is_not_positive_definite() {
        let a = [4.0, 2.0, 2.0, 3.0];
        let l = cholesky(&a, 2).unwrap();
        let x = solve(&l, 2, &[2.0, 1.0]);
        assert!((4.0 * x[0] + 2.0 * x[1] - 2.0).abs() < 1e-12);
        assert!((2.0 * x[0] + 3.0 * x[1] - 1.0).abs() < 1e-12);
        assert!(cholesky(&[1.0, 1.0, 1.0, 1.0], 2).is_none());
        assert!(cholesky(&[f64::NAN], 1).is_none());
    }
}
