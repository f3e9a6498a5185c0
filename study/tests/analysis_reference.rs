//! `diaphane analyze --unit participant` against scipy and statsmodels, and why it is
//! the default: participant-level intervals cover at their nominal level in the
//! thesis's design, trial-level ones do not.
//!
//! The reference values are in `tests/data/analysis-vectors.json`, made from the
//! datasets beside it by `scripts/reference/analysis-vectors.py` (scipy's t and Welch
//! tests, statsmodels' `CompareMeans`, `anova_oneway` and `multipletests`, and
//! `MixedLM` fitted by REML with tight tolerances).

use diaphane_study::analysis::{Dataset, Observation, Options, Part, Report, Unit, VARIABLES, Var, domain, read_csv};
use serde_json::Value;

fn data_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data")
}

fn report_of(name: &str, unit: Unit) -> Report {
    let csv = std::fs::read(data_dir().join(format!("analysis-{name}.csv"))).unwrap();
    read_csv(csv.as_slice(), false)
        .unwrap()
        .report(&Options {
            unit,
            ..Default::default()
        })
        .unwrap()
}

/// Relative agreement, with an absolute floor for values near 0.
fn close(ours: f64, theirs: f64, rel: f64, abs: f64) -> bool {
    (ours - theirs).abs() <= abs.max(rel * theirs.abs())
}

fn num(v: &Value) -> Option<f64> {
    v.as_f64()
}

/// The range of the variable named in `w["variable"]`.
fn range_of(w: &Value) -> (f64, f64) {
    domain(Var::by_name(w["variable"].as_str().unwrap()).unwrap())
}

#[test]
fn participant_level_statistics_match_scipy_and_statsmodels() {
    let vectors: Value =
        serde_json::from_str(&std::fs::read_to_string(data_dir().join("analysis-vectors.json")).unwrap()).unwrap();
    let datasets = vectors["datasets"].as_object().unwrap();
    assert_eq!(datasets.len(), 3);
    let mut checked = 0;
    for (name, want) in datasets {
        let r = report_of(name, Unit::Participant);
        assert_eq!(r.unit, Unit::Participant);
        // Signed tilt errors are read and not summarised (|tilt error| is): the vectors
        // have none, the report none either, and it says how many it left out.
        assert!(r.summaries.iter().all(|s| s.variable != Var::TiltError), "{name}");
        assert!(r.comparisons.iter().all(|c| c.variable != Var::TiltError));
        assert!(r.omnibus.iter().all(|o| o.variable != Var::TiltError));
        assert!(r.mixed.iter().all(|m| m.variable != Var::TiltError));
        let tilt = r.left_out.iter().find(|l| l.variable == Var::TiltError).unwrap();
        assert!(
            tilt.values > 0 && tilt.reason.contains("abs_tilt_error_deg"),
            "{tilt:?}"
        );
        for w in want["summaries"].as_array().unwrap() {
            let s = r
                .summaries
                .iter()
                .find(|s| {
                    s.part.as_str() == w["part"]
                        && s.variable.name() == w["variable"]
                        && s.method == w["method"]
                        && s.model.is_none()
                })
                .unwrap_or_else(|| panic!("{name}: no summary for {w}"));
            assert_eq!(s.n, w["n"].as_u64().unwrap(), "{name}: {w}");
            assert_eq!(s.n, s.participants, "{name}: n counts participants");
            assert!(
                close(s.estimate.unwrap(), w["estimate"].as_f64().unwrap(), 1e-9, 1e-12),
                "{name}: {s:?} vs {w}"
            );
            // Rates', angles' and times' intervals are cut to their range ([0, 1],
            // [0, 180]° for the angular error, …, [50, 1800000] ms); scipy's are not.
            let (lo, hi) = range_of(w);
            let cut = |x: f64| x.clamp(lo, hi);
            match (num(&w["ci_low"]), num(&w["ci_high"])) {
                (Some(lo), Some(hi)) => {
                    assert!(close(s.ci_low.unwrap(), cut(lo), 1e-9, 1e-12), "{name}: {s:?} vs {w}");
                    assert!(close(s.ci_high.unwrap(), cut(hi), 1e-9, 1e-12), "{name}: {s:?} vs {w}");
                }
                _ => assert!(s.ci_low.is_none() && s.note.is_some(), "{name}: {s:?}"),
            }
            checked += 1;
        }
        for w in want["comparisons"].as_array().unwrap() {
            let c = r
                .comparisons
                .iter()
                .find(|c| {
                    c.part.as_str() == w["part"] && c.variable.name() == w["variable"] && c.a == w["a"] && c.b == w["b"]
                })
                .unwrap_or_else(|| panic!("{name}: no comparison for {w}"));
            assert_eq!(c.test, w["test"].as_str().unwrap(), "{name}");
            assert_eq!((c.n_a, c.n_b), (w["n_a"].as_u64().unwrap(), w["n_b"].as_u64().unwrap()));
            // A difference lies in ±(its range's width) (of an angle, of a proportion), a
            // ratio of times in [lo/hi, hi/lo]: Diaphane cuts there, scipy does not.
            let (lo, hi) = range_of(w);
            let (least, most) = if w["test"] == "welch-log" {
                (lo / hi, hi / lo)
            } else {
                (-(hi - lo), hi - lo)
            };
            for (ours, key) in [
                (c.estimate, "estimate"),
                (c.ci_low, "ci_low"),
                (c.ci_high, "ci_high"),
                (c.p, "p"),
                (c.p_holm, "p_holm"),
            ] {
                let mut theirs = w[key].as_f64().unwrap();
                if key.starts_with("ci_") {
                    theirs = theirs.clamp(least, most);
                }
                assert!(
                    close(ours.unwrap(), theirs, 1e-7, 1e-12),
                    "{name}: {key} {ours:?} vs {theirs} in {w}"
                );
            }
            checked += 1;
        }
        for w in want["omnibus"].as_array().unwrap() {
            let o = r
                .omnibus
                .iter()
                .find(|o| o.part.as_str() == w["part"] && o.variable.name() == w["variable"])
                .unwrap_or_else(|| panic!("{name}: no omnibus for {w}"));
            assert_eq!(o.test, w["test"].as_str().unwrap(), "{name}");
            for (ours, key) in [(o.statistic, "statistic"), (o.df1, "df1"), (o.df2, "df2"), (o.p, "p")] {
                let theirs = w[key].as_f64().unwrap();
                assert!(
                    close(ours.unwrap(), theirs, 1e-7, 1e-12),
                    "{name}: {key} {ours:?} vs {theirs} in {w}"
                );
            }
            checked += 1;
        }
        for w in want["mixed"].as_array().unwrap() {
            let m = r
                .mixed
                .iter()
                .find(|m| m.part.as_str() == w["part"] && m.variable.name() == w["variable"])
                .unwrap_or_else(|| panic!("{name}: no mixed model for {w}"));
            assert_eq!(m.reference.as_deref(), w["reference"].as_str(), "{name}");
            assert_eq!(m.log, w["log"].as_bool().unwrap());
            assert_eq!(m.n_trials, w["n_trials"].as_u64().unwrap());
            assert_eq!(m.n_participants, w["n_participants"].as_u64().unwrap());
            // statsmodels' optimisers agree among themselves to about 1e-7 on these
            // data; a participant SD on the boundary (0) is matched absolutely.
            let sd = m.residual_sd.unwrap();
            assert!(sd > 0.0);
            assert!(
                close(m.residual_sd.unwrap(), w["residual_sd"].as_f64().unwrap(), 1e-5, 0.0),
                "{name}: {m:?}"
            );
            assert!(
                close(
                    m.participant_sd.unwrap(),
                    w["participant_sd"].as_f64().unwrap(),
                    1e-4,
                    1e-3 * sd
                ),
                "{name}: {m:?} vs {w}"
            );
            let effects = w["effects"].as_array().unwrap();
            assert_eq!(m.effects.len(), effects.len());
            for (e, we) in m.effects.iter().zip(effects) {
                assert_eq!(e.method, we["method"].as_str().unwrap());
                // Within 1e-5 of the effect's standard error (or of the value, when
                // larger): an interval's end near 0 is not held to a relative bound.
                let se = we["se"].as_f64().unwrap();
                for (ours, key) in [
                    (e.estimate, "estimate"),
                    (e.se, "se"),
                    (e.ci_low, "ci_low"),
                    (e.ci_high, "ci_high"),
                ] {
                    let theirs = we[key].as_f64().unwrap();
                    assert!(
                        close(ours, theirs, 1e-5, 1e-5 * se),
                        "{name} {}: {key} {ours} vs {theirs}",
                        m.variable
                    );
                }
                assert!(
                    close(e.p, we["p"].as_f64().unwrap(), 1e-4, 1e-10),
                    "{name}: p {} vs {}",
                    e.p,
                    we["p"]
                );
            }
            checked += 1;
        }
    }
    assert!(checked > 200, "{checked} values checked");
}

#[test]
fn trial_level_output_is_labelled_and_counts_trials() {
    let p = report_of("thesis-design", Unit::Participant);
    let t = report_of("thesis-design", Unit::Trial);
    assert_eq!(t.unit, Unit::Trial);
    let find = |r: &Report| {
        r.summaries
            .iter()
            .find(|s| s.part == Part::Shape && s.variable == Var::AngleError && s.method == "classic")
            .unwrap()
            .clone()
    };
    let (ps, ts) = (find(&p), find(&t));
    assert_eq!((ps.n, ps.participants, ps.trials), (8, 8, 128));
    assert_eq!((ts.n, ts.participants, ts.trials), (128, 8, 128));
    // The same point estimate in a balanced design, a far narrower trial-level interval.
    assert!((ps.estimate.unwrap() - ts.estimate.unwrap()).abs() < 1e-9);
    assert!(ts.ci_high.unwrap() - ts.ci_low.unwrap() < 0.8 * (ps.ci_high.unwrap() - ps.ci_low.unwrap()));
    let rate = |r: &Report| {
        r.comparisons
            .iter()
            .find(|c| c.variable == Var::DepthError)
            .unwrap()
            .test
    };
    assert_eq!((rate(&p), rate(&t)), ("welch", "newcombe"));
    // The mixed model does not depend on the unit.
    assert_eq!(p.mixed, t.mixed);
    let json = serde_json::to_value(&p).unwrap();
    assert_eq!(json["unit"], "participant");
    // Five shape variables and three times: the angles but the signed tilt, and time_ms.
    assert!(json["mixed"].as_array().unwrap().len() == 7);
}

/// A seeded standard normal (Box–Muller over a 64-bit LCG): the simulation needs no
/// crate and is the same on every machine.
struct Normal(u64);

impl Normal {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (u, v) = (self.uniform(), self.uniform());
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
}

/// 300 simulated null studies in the thesis's design: 32 participants, 8 per method,
/// 16 shape trials each (4 per model), participant SD 6°, trial SD 9°, no method effect.
/// Every pairwise 95 % interval of the error's difference either covers the true 0 or
/// not; participant-level intervals must cover 95 % ± 3 % of the time, trial-level ones
/// fall far short (the study-validity review measured 59 %). The errors are normal, so
/// some are below 0: they are a signed error (slant error, whose range [−90, 90]° they
/// stay in), not an angular error, which cannot be negative and would be refused.
#[test]
fn participant_level_intervals_cover_at_their_nominal_level_and_trial_level_ones_do_not() {
    let methods = ["classic", "ghosting", "labels-over", "opaque"];
    let models = ["adk", "adr1", "gramicidin", "hiv-protease"];
    let angle = VARIABLES.iter().position(|v| v.name == "slant_error_deg").unwrap();
    let mut rng = Normal(2018);
    let (mut covered, mut total) = ([0u32; 2], 0u32);
    for study in 0..300 {
        let mut data = Dataset::new(false);
        for p in 0..32 {
            let offset = 6.0 * rng.next();
            for model in models {
                for _ in 0..4 {
                    let mut o = Observation {
                        participant: format!("{study}-{p}"),
                        method: methods[p % 4].into(),
                        model: model.into(),
                        part: "shape".into(),
                        ..Default::default()
                    };
                    o.values[angle] = Some(25.0 + offset + 9.0 * rng.next());
                    data.add(&o).unwrap();
                }
            }
        }
        for (k, unit) in [Unit::Participant, Unit::Trial].into_iter().enumerate() {
            let r = data
                .report(&Options {
                    unit,
                    ..Default::default()
                })
                .unwrap();
            for c in r.comparisons.iter().filter(|c| c.variable == Var::SlantError) {
                if c.ci_low.unwrap() <= 0.0 && 0.0 <= c.ci_high.unwrap() {
                    covered[k] += 1;
                }
                if k == 0 {
                    total += 1;
                }
            }
        }
    }
    assert_eq!(total, 300 * 6);
    let rate = covered.map(|c| c as f64 / total as f64);
    eprintln!("coverage: participant level {:.3}, trial level {:.3}", rate[0], rate[1]);
    assert!(
        (rate[0] - 0.95).abs() <= 0.03,
        "participant-level coverage {:.3}",
        rate[0]
    );
    assert!(rate[1] < 0.80, "trial-level coverage {:.3}", rate[1]);
}
