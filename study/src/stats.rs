//! The statistics of a study's results (thesis sec. 5.5, done right at the edges): pure
//! functions over slices, used by `analysis` for the dashboard and `diaphane analyze`.
//!
//! Every function answers `Err(NoEstimate)` with a reason where a number cannot be
//! computed (no data, one observation, groups that do not vary in a comparison) —
//! never NaN, never a panic. A sample whose values are all equal has an interval of no
//! width (what the formula gives; `analysis` adds a note).
//! Distributions come from statrs; each is only asked for what it defines (degrees of
//! freedom finite and positive, probabilities strictly inside (0, 1)).

use statrs::distribution::{Beta, ChiSquared, ContinuousCDF, FisherSnedecor, Normal, StudentsT};

/// Why an estimate or an interval could not be computed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct NoEstimate(pub String);

pub type Stat<T> = Result<T, NoEstimate>;

fn none<T>(why: impl Into<String>) -> Stat<T> {
    Err(NoEstimate(why.into()))
}

/// A confidence level strictly between 0 and 1 (0.90, 0.95 and 0.99 in the dashboard).
pub fn check_confidence(c: f64) -> Stat<f64> {
    if c > 0.0 && c < 1.0 {
        Ok(c)
    } else {
        none(format!("confidence must be in (0, 1), got {c}"))
    }
}

/// The standard normal quantile z with P(Z ≤ z) = p, for p in (0, 1).
pub fn z_quantile(p: f64) -> f64 {
    Normal::new(0.0, 1.0).expect("the standard normal").inverse_cdf(p)
}

fn t_quantile(p: f64, df: f64) -> Stat<f64> {
    if !(df.is_finite() && df > 0.0) {
        return none(format!("degrees of freedom {df}"));
    }
    Ok(StudentsT::new(0.0, 1.0, df)
        .map_err(|e| NoEstimate(e.to_string()))?
        .inverse_cdf(p))
}

/// Two-sided p of a t statistic.
fn t_two_sided_p(t: f64, df: f64) -> Stat<f64> {
    if !(df.is_finite() && df > 0.0) {
        return none(format!("degrees of freedom {df}"));
    }
    let d = StudentsT::new(0.0, 1.0, df).map_err(|e| NoEstimate(e.to_string()))?;
    Ok((2.0 * d.cdf(-t.abs())).clamp(0.0, 1.0))
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Interval {
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
}

/// [lo, hi] cut to [min, max], never past the estimate; and whether anything was cut.
fn cut_to(estimate: f64, lo: f64, hi: f64, min: f64, max: f64) -> (f64, f64, bool) {
    let (l, h) = (lo.max(min).min(estimate), hi.min(max).max(estimate));
    (l, h, l != lo || h != hi)
}

impl Interval {
    /// The interval cut to [min, max], the range its quantity lies in (a mean of values
    /// in [0, 180] lies there too), and whether it was cut. The true value lies in the
    /// range, so cutting never removes it: the interval covers exactly as often as
    /// before. An estimate outside the range (values outside it, which `analysis`
    /// refuses) keeps its place inside its interval.
    pub fn within(self, min: f64, max: f64) -> (Interval, bool) {
        let (low, high, cut) = cut_to(self.estimate, self.low, self.high, min, max);
        (Interval { low, high, ..self }, cut)
    }
}

fn finite(xs: &[f64]) -> Stat<()> {
    if xs.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        none("a value is not a finite number")
    }
}

pub fn mean(xs: &[f64]) -> Stat<f64> {
    finite(xs)?;
    if xs.is_empty() {
        return none("no data");
    }
    Ok(xs.iter().sum::<f64>() / xs.len() as f64)
}

/// Sample standard deviation (n − 1).
pub fn sd(xs: &[f64]) -> Stat<f64> {
    let m = mean(xs)?;
    if xs.len() < 2 {
        return none("n = 1: no standard deviation");
    }
    Ok((xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64).sqrt())
}

/// Mean with a t interval (angular, tilt and slant errors).
pub fn mean_t(xs: &[f64], confidence: f64) -> Stat<Interval> {
    check_confidence(confidence)?;
    let m = mean(xs)?;
    let s = sd(xs)?;
    let half = t_quantile(0.5 + confidence / 2.0, (xs.len() - 1) as f64)? * s / (xs.len() as f64).sqrt();
    Ok(Interval {
        estimate: m,
        low: m - half,
        high: m + half,
    })
}

/// Geometric mean with a t interval on log times, back-transformed (Sauro & Lewis):
/// the asymmetric completion-time intervals of the thesis. Times must be positive.
pub fn geometric_mean_t(times: &[f64], confidence: f64) -> Stat<Interval> {
    if times.iter().any(|t| !(*t > 0.0)) {
        return none("times must be positive to take their logarithm");
    }
    let logs: Vec<f64> = times.iter().map(|t| t.ln()).collect();
    let i = mean_t(&logs, confidence)?;
    Ok(Interval {
        estimate: i.estimate.exp(),
        low: i.low.exp(),
        high: i.high.exp(),
    })
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RateInterval {
    AdjustedWald,
    Wilson,
    ClopperPearson,
}

/// Written as its name (`adjusted-wald`, …), as `--rate-interval` takes it.
impl serde::Serialize for RateInterval {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl RateInterval {
    pub fn name(self) -> &'static str {
        match self {
            RateInterval::AdjustedWald => "adjusted-wald",
            RateInterval::Wilson => "wilson",
            RateInterval::ClopperPearson => "clopper-pearson",
        }
    }
}

/// A proportion x/n with its interval. Exact at the edges: x = 0 has lower bound 0,
/// x = n upper bound 1 (no rounding below 0 or above 1), n = 1 works, n = 0 is no data.
pub fn proportion(x: u64, n: u64, confidence: f64, kind: RateInterval) -> Stat<Interval> {
    check_confidence(confidence)?;
    if n == 0 {
        return none("no data");
    }
    if x > n {
        return none(format!("{x} successes out of {n}"));
    }
    let (xf, nf) = (x as f64, n as f64);
    let p = xf / nf;
    let alpha = 1.0 - confidence;
    let z = z_quantile(1.0 - alpha / 2.0);
    let (low, high) = match kind {
        RateInterval::Wilson => {
            let centre = (xf + z * z / 2.0) / (nf + z * z);
            let half = z / (nf + z * z) * (xf * (nf - xf) / nf + z * z / 4.0).sqrt();
            (centre - half, centre + half)
        }
        RateInterval::AdjustedWald => {
            let nt = nf + z * z;
            let pt = (xf + z * z / 2.0) / nt;
            let half = z * (pt * (1.0 - pt) / nt).sqrt();
            (pt - half, pt + half)
        }
        RateInterval::ClopperPearson => {
            let low = if x == 0 {
                0.0
            } else {
                Beta::new(xf, nf - xf + 1.0)
                    .map_err(|e| NoEstimate(e.to_string()))?
                    .inverse_cdf(alpha / 2.0)
            };
            let high = if x == n {
                1.0
            } else {
                Beta::new(xf + 1.0, nf - xf)
                    .map_err(|e| NoEstimate(e.to_string()))?
                    .inverse_cdf(1.0 - alpha / 2.0)
            };
            (low, high)
        }
    };
    Ok(Interval {
        estimate: p,
        low: if x == 0 { 0.0 } else { low.clamp(0.0, 1.0) },
        high: if x == n { 1.0 } else { high.clamp(0.0, 1.0) },
    })
}

/// A difference of two groups with its interval and test.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    /// a − b, or a / b for log-scale comparisons.
    pub estimate: f64,
    pub low: f64,
    pub high: f64,
    pub p: f64,
    /// Welch's statistic and degrees of freedom (z for proportions, df infinite).
    pub statistic: f64,
    pub df: f64,
}

impl Comparison {
    /// The interval cut to [min, max], the range the difference lies in, and whether it
    /// was cut (as [`Interval::within`]; the test is unchanged).
    pub fn within(self, min: f64, max: f64) -> (Comparison, bool) {
        let (low, high, cut) = cut_to(self.estimate, self.low, self.high, min, max);
        (Comparison { low, high, ..self }, cut)
    }
}

/// Welch's t test of mean(a) − mean(b) with its interval.
pub fn welch(a: &[f64], b: &[f64], confidence: f64) -> Stat<Comparison> {
    check_confidence(confidence)?;
    let (ma, mb) = (mean(a)?, mean(b)?);
    let (sa, sb) = (sd(a)?, sd(b)?);
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let (va, vb) = (sa * sa / na, sb * sb / nb);
    let se = (va + vb).sqrt();
    if !(se > 0.0) {
        return none("neither group varies: no test");
    }
    let df = (va + vb).powi(2) / (va * va / (na - 1.0) + vb * vb / (nb - 1.0));
    let diff = ma - mb;
    let t = diff / se;
    let half = t_quantile(0.5 + confidence / 2.0, df)? * se;
    Ok(Comparison {
        estimate: diff,
        low: diff - half,
        high: diff + half,
        p: t_two_sided_p(t, df)?,
        statistic: t,
        df,
    })
}

/// Welch's test on log times: the ratio of geometric means a / b with its interval.
pub fn welch_log(a: &[f64], b: &[f64], confidence: f64) -> Stat<Comparison> {
    if a.iter().chain(b).any(|t| !(*t > 0.0)) {
        return none("times must be positive to take their logarithm");
    }
    let la: Vec<f64> = a.iter().map(|t| t.ln()).collect();
    let lb: Vec<f64> = b.iter().map(|t| t.ln()).collect();
    let c = welch(&la, &lb, confidence)?;
    Ok(Comparison {
        estimate: c.estimate.exp(),
        low: c.low.exp(),
        high: c.high.exp(),
        ..c
    })
}

/// The difference of two proportions x1/n1 − x2/n2: Newcombe's hybrid score interval
/// (his method 10, from the two Wilson intervals) and the two-proportion z test's p.
pub fn newcombe(x1: u64, n1: u64, x2: u64, n2: u64, confidence: f64) -> Stat<Comparison> {
    let a = proportion(x1, n1, confidence, RateInterval::Wilson)?;
    let b = proportion(x2, n2, confidence, RateInterval::Wilson)?;
    let d = a.estimate - b.estimate;
    let low = d - ((a.estimate - a.low).powi(2) + (b.high - b.estimate).powi(2)).sqrt();
    let high = d + ((a.high - a.estimate).powi(2) + (b.estimate - b.low).powi(2)).sqrt();
    let pooled = (x1 + x2) as f64 / (n1 + n2) as f64;
    let se = (pooled * (1.0 - pooled) * (1.0 / n1 as f64 + 1.0 / n2 as f64)).sqrt();
    // Both groups all 0 or all 1: no difference and no variance — p = 1.
    let (z, p) = if se > 0.0 {
        let z = d / se;
        (
            z,
            (2.0 * Normal::new(0.0, 1.0).expect("N(0,1)").sf(z.abs())).clamp(0.0, 1.0),
        )
    } else {
        (0.0, 1.0)
    };
    Ok(Comparison {
        estimate: d,
        low: low.max(-1.0),
        high: high.min(1.0),
        p,
        statistic: z,
        df: f64::INFINITY,
    })
}

/// Holm's step-down adjustment of p values (same order as given).
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut out = vec![0.0; m];
    let mut running: f64 = 0.0;
    for (k, &i) in order.iter().enumerate() {
        let adjusted = ((m - k) as f64 * p[i]).min(1.0);
        running = running.max(adjusted);
        out[i] = running;
    }
    out
}

/// Hedges' g: Cohen's d with the pooled SD, corrected for small samples.
pub fn hedges_g(a: &[f64], b: &[f64]) -> Stat<f64> {
    let (ma, mb) = (mean(a)?, mean(b)?);
    let (sa, sb) = (sd(a)?, sd(b)?);
    let (na, nb) = (a.len() as f64, b.len() as f64);
    let pooled = (((na - 1.0) * sa * sa + (nb - 1.0) * sb * sb) / (na + nb - 2.0)).sqrt();
    if !(pooled > 0.0) {
        return none("neither group varies: no effect size");
    }
    let j = 1.0 - 3.0 / (4.0 * (na + nb) - 9.0);
    Ok(j * (ma - mb) / pooled)
}

/// An omnibus test's statistic (Welch's F, or Pearson's χ² with `df2` infinite), its
/// degrees of freedom and p.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Anova {
    pub f: f64,
    pub df1: f64,
    pub df2: f64,
    pub p: f64,
}

pub fn welch_anova(groups: &[&[f64]]) -> Stat<Anova> {
    let k = groups.len();
    if k < 2 {
        return none("at least two groups are needed");
    }
    let mut w = Vec::with_capacity(k);
    let mut m = Vec::with_capacity(k);
    let mut n = Vec::with_capacity(k);
    for g in groups {
        let s = sd(g)?;
        if !(s > 0.0) {
            return none("a group does not vary: Welch's ANOVA is undefined");
        }
        w.push(g.len() as f64 / (s * s));
        m.push(mean(g)?);
        n.push(g.len() as f64);
    }
    let sw: f64 = w.iter().sum();
    let mw = w.iter().zip(&m).map(|(w, m)| w * m).sum::<f64>() / sw;
    let kf = k as f64;
    let a = w.iter().zip(&m).map(|(w, m)| w * (m - mw).powi(2)).sum::<f64>() / (kf - 1.0);
    let lambda: f64 = w.iter().zip(&n).map(|(w, n)| (1.0 - w / sw).powi(2) / (n - 1.0)).sum();
    let b = 1.0 + 2.0 * (kf - 2.0) / (kf * kf - 1.0) * lambda;
    let f = a / b;
    let (df1, df2) = (kf - 1.0, (kf * kf - 1.0) / (3.0 * lambda));
    let dist = FisherSnedecor::new(df1, df2).map_err(|e| NoEstimate(e.to_string()))?;
    Ok(Anova {
        f,
        df1,
        df2,
        // The upper tail directly: 1 − cdf would round small p to 0.
        p: dist.sf(f).clamp(0.0, 1.0),
    })
}

/// Pearson's chi-square test that k proportions x_i / n_i are equal (the k × 2 table of
/// errors and non-errors, no continuity correction): the omnibus test for error rates.
/// For two groups its statistic is the two-proportion z of [`newcombe`] squared.
pub fn chi_square_rates(groups: &[(u64, u64)]) -> Stat<Anova> {
    if groups.len() < 2 {
        return none("at least two groups are needed");
    }
    if let Some((x, n)) = groups.iter().find(|(x, n)| x > n || *n == 0) {
        return none(format!("a group has {x} errors out of {n}"));
    }
    let total: f64 = groups.iter().map(|g| g.1 as f64).sum();
    let errors: f64 = groups.iter().map(|g| g.0 as f64).sum();
    if errors == 0.0 || errors == total {
        return none("every group is all errors or all correct: no test");
    }
    let p = errors / total;
    let statistic: f64 = groups
        .iter()
        .map(|&(x, n)| {
            let (x, n) = (x as f64, n as f64);
            let (e1, e0) = (n * p, n * (1.0 - p));
            (x - e1).powi(2) / e1 + ((n - x) - e0).powi(2) / e0
        })
        .sum();
    let df = (groups.len() - 1) as f64;
    let dist = ChiSquared::new(df).map_err(|e| NoEstimate(e.to_string()))?;
    Ok(Anova {
        f: statistic,
        df1: df,
        df2: f64::INFINITY,
        p: dist.sf(statistic).clamp(0.0, 1.0),
    })
}

/// Precision planner for a mean: the smallest n whose t interval's half-width, for the
/// standard deviation `sd`, is at most `half_width`.
pub fn participants_for_mean(sd: f64, half_width: f64, confidence: f64) -> Stat<u64> {
    check_confidence(confidence)?;
    if !(sd >= 0.0 && sd.is_finite() && half_width > 0.0 && half_width.is_finite()) {
        return none("the SD must be ≥ 0 and the half-width > 0");
    }
    if sd == 0.0 {
        return Ok(2);
    }
    let z = z_quantile(0.5 + confidence / 2.0);
    // Start from the normal approximation and walk up to where t's half-width fits.
    let normal = (z * sd / half_width).powi(2).ceil();
    if !(normal < 1e9) {
        return none("more than a billion observations would be needed");
    }
    let start = (normal as u64).max(2);
    for n in start..start + 1_000_000 {
        if t_quantile(0.5 + confidence / 2.0, (n - 1) as f64)? * sd / (n as f64).sqrt() <= half_width {
            return Ok(n);
        }
    }
    none("more than a million observations would be needed")
}

/// Precision planner for a rate: the smallest n whose adjusted-Wald half-width around
/// the proportion `p` is at most `half_width` (use 0.5 when nothing is known: the worst
/// case). The half-width is that of p̃ = (np + z²/2)/(n + z²), not of p: near 0 and 1 the
/// adjustment is what sets n (p = 0 still needs about 50 observations for ±0.05).
pub fn participants_for_rate(p: f64, half_width: f64, confidence: f64) -> Stat<u64> {
    check_confidence(confidence)?;
    if !((0.0..=1.0).contains(&p) && half_width > 0.0 && half_width < 1.0) {
        return none("the proportion must be in [0, 1] and the half-width in (0, 1)");
    }
    let z = z_quantile(0.5 + confidence / 2.0);
    let half = |n: f64| {
        let nt = n + z * z;
        let pt = (n * p + z * z / 2.0) / nt;
        z * (pt * (1.0 - pt) / nt).sqrt()
    };
    // The half-width falls as n grows (p̃ moves from ½ toward p, ñ grows): bisect.
    const MAX: u64 = 1_000_000_000;
    if half(MAX as f64) > half_width {
        return none("more than a billion observations would be needed");
    }
    let (mut lo, mut hi) = (0u64, MAX);
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if half(mid as f64) <= half_width {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok(hi.max(1))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn chi_square_of_rates_at_a_known_table_and_its_edges() {
        // 10/30 vs 20/30: expected 15 everywhere, χ² = 4 · 25 / 15, p = P(χ²₁ > 6.667).
        let c = chi_square_rates(&[(10, 30), (20, 30)]).unwrap();
        assert!((c.f - 20.0 / 3.0).abs() < 1e-12, "{c:?}");
        assert!((c.p - 0.009_823_274_507_519_4).abs() < 1e-9, "{c:?}");
        assert!(chi_square_rates(&[(0, 5), (0, 7)]).unwrap_err().0.contains("no test"));
        assert!(chi_square_rates(&[(5, 5), (7, 7)]).is_err());
        assert!(chi_square_rates(&[(1, 5)]).is_err());
        assert!(chi_square_rates(&[(1, 5), (0, 0)]).is_err());
        assert!(chi_square_rates(&[(6, 5), (1, 2)]).is_err());
    }

    proptest! {
        /// Two groups: Pearson's χ² is the two-proportion z squared, and p agrees.
        #[test]
        fn chi_square_of_two_rates_is_z_squared(x1 in 0u64..40, extra1 in 1u64..40, x2 in 0u64..40, extra2 in 1u64..40) {
            let (n1, n2) = (x1 + extra1, x2 + extra2);
            prop_assume!(x1 + x2 > 0);
            let c = chi_square_rates(&[(x1, n1), (x2, n2)]).unwrap();
            let z = newcombe(x1, n1, x2, n2, 0.95).unwrap();
            prop_assert!((c.f - z.statistic * z.statistic).abs() <= 1e-9 * c.f.max(1.0));
            prop_assert!((c.p - z.p).abs() <= 1e-9);
        }
    }

    #[test]
    fn edges_answer_with_reasons_not_nan() {
        assert!(mean(&[]).is_err());
        assert!(mean_t(&[3.0], 0.95).unwrap_err().0.contains("n = 1"));
        assert!(mean_t(&[1.0, f64::NAN], 0.95).is_err());
        assert!(
            proportion(0, 0, 0.95, RateInterval::Wilson)
                .unwrap_err()
                .0
                .contains("no data")
        );
        assert!(proportion(3, 2, 0.95, RateInterval::Wilson).is_err());
        assert!(welch(&[1.0, 1.0], &[2.0, 2.0], 0.95).unwrap_err().0.contains("varies"));
        assert!(geometric_mean_t(&[0.0, 1.0], 0.95).is_err());
        assert!(check_confidence(1.0).is_err() && check_confidence(0.0).is_err());
        for kind in [
            RateInterval::AdjustedWald,
            RateInterval::Wilson,
            RateInterval::ClopperPearson,
        ] {
            // n = 1 works and the edges are exact.
            let zero = proportion(0, 1, 0.95, kind).unwrap();
            let one = proportion(1, 1, 0.95, kind).unwrap();
            assert_eq!((zero.estimate, zero.low), (0.0, 0.0), "{kind:?}");
            assert_eq!((one.estimate, one.high), (1.0, 1.0), "{kind:?}");
            assert!(zero.high > 0.0 && zero.high < 1.0 && one.low > 0.0 && one.low < 1.0);
        }
        // p = 0 and p = 1 in both groups: no difference, p = 1, a finite interval.
        let c = newcombe(0, 10, 0, 12, 0.95).unwrap();
        assert_eq!((c.estimate, c.p), (0.0, 1.0));
        assert!(c.low.is_finite() && c.high.is_finite());
    }

    #[test]
    fn cutting_to_a_range_keeps_the_estimate_inside() {
        let i = |estimate, low, high| Interval { estimate, low, high };
        // n = 3 errors of 0, 0 and 3 degrees: the t interval reaches below 0.
        let t = mean_t(&[0.0, 0.0, 3.0], 0.95).unwrap();
        assert!(t.low < 0.0);
        let (cut, was) = t.within(0.0, 180.0);
        assert!(was && cut.low == 0.0 && cut.high == t.high && cut.estimate == 1.0);
        // Inside: untouched. At the bound, of no width: untouched.
        assert_eq!(i(5.0, 1.0, 9.0).within(0.0, 180.0), (i(5.0, 1.0, 9.0), false));
        assert_eq!(i(0.0, 0.0, 0.0).within(0.0, 180.0), (i(0.0, 0.0, 0.0), false));
        assert_eq!(
            i(180.0, 170.0, 190.0).within(0.0, 180.0),
            (i(180.0, 170.0, 180.0), true)
        );
        // Both ends.
        assert_eq!(i(0.5, -0.2, 1.3).within(0.0, 1.0), (i(0.5, 0.0, 1.0), true));
        // An estimate outside the range (values that analysis refuses) stays inside its
        // interval.
        let (o, _) = i(200.0, 190.0, 210.0).within(0.0, 180.0);
        assert!(o.low <= o.estimate && o.estimate <= o.high, "{o:?}");
        // A comparison: the interval is cut, the test kept.
        let w = welch(&[0.0, 0.0, 3.0], &[178.0, 180.0, 180.0], 0.95).unwrap();
        let (c, was) = w.within(-180.0, 180.0);
        assert!(
            was && c.low == -180.0 && c.p == w.p && c.estimate == w.estimate,
            "{w:?}"
        );
    }

    #[test]
    fn welch_anova_of_two_groups_is_welch_t_squared() {
        let a = [1.0, 2.0, 4.0, 7.0];
        let b = [10.0, 12.0, 11.0, 15.0, 10.0];
        let w = welch(&a, &b, 0.95).unwrap();
        let an = welch_anova(&[&a, &b]).unwrap();
        assert!((an.f - w.statistic * w.statistic).abs() < 1e-9);
        assert!((an.df2 - w.df).abs() < 1e-9);
        assert!((an.p - w.p).abs() < 1e-9);
    }

    #[test]
    fn planners_reach_their_half_width() {
        let n = participants_for_mean(10.0, 2.0, 0.95).unwrap();
        let xs_half = |n: u64| t_quantile(0.975, (n - 1) as f64).unwrap() * 10.0 / (n as f64).sqrt();
        assert!(xs_half(n) <= 2.0 && xs_half(n - 1) > 2.0, "{n}");
        let r = participants_for_rate(0.5, 0.1, 0.95).unwrap();
        let i = proportion(r / 2, r, 0.95, RateInterval::AdjustedWald).unwrap();
        assert!((i.high - i.low) / 2.0 <= 0.1 + 1e-9, "{r}: {i:?}");
        // Near 0 and 1 the adjusted interval sets n: the smallest n that reaches ±0.05
        // at the observed proportion, and n − 1 does not.
        for p in [0.0, 0.05, 0.5, 0.9, 1.0] {
            let n = participants_for_rate(p, 0.05, 0.95).unwrap();
            let half = |n: u64| {
                let x = (p * n as f64).round() as u64;
                let i = proportion(x, n, 0.95, RateInterval::AdjustedWald).unwrap();
                let z = z_quantile(0.975);
                let nt = n as f64 + z * z;
                let pt = (p * n as f64 + z * z / 2.0) / nt;
                (z * (pt * (1.0 - pt) / nt).sqrt(), i)
            };
            assert!(half(n).0 <= 0.05 && half(n - 1).0 > 0.05, "p = {p}: {n}");
            if p == 0.0 {
                assert!((45..=60).contains(&n), "p = 0 needs about 50, got {n}");
                assert!(half(n).1.high <= 0.1 + 1e-9, "the interval at p = 0 is [0, ~0.1]");
            }
        }
        assert!(participants_for_mean(10.0, 1e-12, 0.95).is_err(), "no overflow");
        assert!(participants_for_rate(0.5, 1e-9, 0.95).is_err());
    }

    proptest! {
        #[test]
        fn proportion_intervals_contain_their_estimate_inside_0_1(n in 1u64..500, k in 0u64..500, c in prop::sample::select(vec![0.9, 0.95, 0.99])) {
            let x = k % (n + 1);
            for kind in [RateInterval::AdjustedWald, RateInterval::Wilson, RateInterval::ClopperPearson] {
                let i = proportion(x, n, c, kind).unwrap();
                prop_assert!(0.0 <= i.low && i.low <= i.estimate && i.estimate <= i.high && i.high <= 1.0, "{:?} {} {} {:?}", kind, x, n, i);
            }
        }

        #[test]
        fn holm_is_monotone_and_bounded(p in proptest::collection::vec(0.0f64..=1.0, 0..20)) {
            let h = holm(&p);
            for (a, b) in p.iter().zip(&h) {
                prop_assert!(b >= a && *b <= 1.0);
            }
            let mut pairs: Vec<(f64, f64)> = p.iter().copied().zip(h.iter().copied()).collect();
            pairs.sort_by(|x, y| x.0.total_cmp(&y.0));
            for w in pairs.windows(2) {
                prop_assert!(w[0].1 <= w[1].1);
            }
        }
    }
}
