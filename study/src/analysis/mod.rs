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

mod dataset;
mod reading;
mod report;
mod table;

pub use dataset::*;
pub use report::*;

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

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(participant: &str, method: &str, part: &str, var: &str, x: f64) -> Observation {
        Observation::one(participant, method, "bunny", part, Var::by_name(var).unwrap(), x)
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
        assert_eq!(r.unit, Unit::Trial);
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
    fn typed_rows_write_the_json_they_always_wrote() {
        // Part, Var, Unit and RateInterval are written as the strings `diaphane analyze`
        // and the dashboard's JSON always carried, which R and pandas scripts select on.
        let mut d = Dataset::new(false);
        for (p, m, x) in [("p1", "a", 0.0), ("p2", "a", 1.0), ("p3", "b", 1.0), ("p4", "b", 1.0)] {
            d.add(&obs(p, m, "depth", "depth_error", x)).unwrap();
            d.add(&obs(p, m, "depth", "time_ms", 900.0 + 100.0 * x)).unwrap();
        }
        let r = d.report(&trial_level()).unwrap();
        let j = serde_json::to_value(&r).unwrap();
        assert_eq!(
            (&j["unit"], &j["rate_interval"]),
            (&serde_json::json!("trial"), &serde_json::json!("adjusted-wald"))
        );
        for table in ["summaries", "comparisons", "omnibus"] {
            let rows = j[table].as_array().unwrap();
            assert!(!rows.is_empty(), "{table}");
            for row in rows {
                assert_eq!(row["part"], "depth", "{table}");
                assert!(
                    ["depth_error", "time_ms"].contains(&row["variable"].as_str().unwrap()),
                    "{table}"
                );
            }
        }

        // Report::of picks one variable's rows of every table, and nothing else.
        let time = r.of(Part::Depth, Var::Time);
        assert_eq!(time.summaries.len(), 2);
        assert!(time.summaries.iter().all(|s| s.variable == Var::Time));
        assert_eq!(
            (time.comparisons.len(), time.omnibus.map(|o| o.test)),
            (1, Some("welch-anova-log"))
        );
        assert_eq!(time.pooled_of("b").map(|s| s.participants), Some(2));
        assert!(time.pooled_of("c").is_none());
        assert!(r.of(Part::Shape, Var::Time).is_empty() && !r.has(Part::Shape) && r.has(Part::Depth));
        // Names pad in the terminal's table like the strings they replace.
        assert_eq!(format!("{:<6}|{:<12}|", Part::Text, Var::Time), "text  |time_ms     |");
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
        assert_eq!(r.unit, Unit::Participant);
        let find = |part: &str, var: &str, m: &str| {
            r.summaries
                .iter()
                .find(|s| s.part.as_str() == part && s.variable.name() == var && s.method == m)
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
            .find(|s| s.variable == Var::DepthError && s.method == "a")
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
        let angle: Vec<&ComparisonRow> = r.comparisons.iter().filter(|c| c.variable == Var::AngleError).collect();
        assert_eq!(angle.len(), 3);
        let p: Vec<f64> = angle.iter().map(|c| c.p.unwrap()).collect();
        let holm = stats::holm(&p);
        for (c, h) in angle.iter().zip(holm) {
            assert_eq!(c.p_holm, Some(h));
            assert!(c.hedges_g.is_some());
        }
        let time = r.comparisons.iter().find(|c| c.variable == Var::Time).unwrap();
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
        assert_eq!((r.left_out[0].variable, r.left_out[0].values), (Var::Time, 1));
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
        let refused = |text: &str| read_csv(text.as_bytes(), false).err().expect("the CSV is refused");
        let e = refused("participant,method\n1,a\n");
        assert!(e.to_string().contains("\"part\""), "{e}");
        let e = refused("participant,method,part\n1,a,shape\n");
        assert!(matches!(e, CsvError::NoVariables), "{e}");
        let e = refused("participant,method,part,time_ms\n1,a,shape,12\n2,a,shape,fast\n").to_string();
        assert!(e.starts_with("line 3:") && e.contains("fast"), "{e}");
        let e = refused("participant,method,part,time_ms\n1,a,shape,12,13\n");
        assert!(e.to_string().starts_with("line 2:"), "{e}");
        // A quoted field over two lines: the next record's line is still right.
        let e = refused(
            "participant,method,part,response,time_ms\r\n1,a,shape,\"two\r\nlines\",12\r\n2,a,shape,x,slow\r\n",
        );
        assert!(e.to_string().starts_with("line 4:"), "{e}");
        let e = refused("participant,method,part,time_ms\n1,a,shape,NaN\n");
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
        let time = r.summaries.iter().find(|s| s.variable == Var::Time).unwrap();
        assert_eq!(time.participants, 4, "50 ms, 30 min, 2 s and 3 s");
        let mean = time.estimate.unwrap();
        assert!(mean > 50.0 && mean.is_finite(), "{mean}");
    }

    #[test]
    fn planner_counts_participants() {
        let s = Summary {
            part: Part::Shape,
            variable: Var::AngleError,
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
            variable: Var::DepthError,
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
            variable: Var::DepthError,
            sd: Some(0.2),
            n: 4,
            ..s.clone()
        };
        assert_eq!(
            participants_needed(&p_rate, Unit::Participant, 0.05, 0.95).unwrap(),
            stats::participants_for_mean(0.2, 0.05, 0.95).unwrap()
        );
        let p_time = Summary {
            variable: Var::Time,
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
