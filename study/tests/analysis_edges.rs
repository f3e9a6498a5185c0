//! Every statistic of the report at its edges — no data, one value, values all equal,
//! values at the bound of their range — in both units: a number where one exists, a
//! `None` with a note where not, never NaN in the report, its JSON or its table, and
//! every interval inside its variable's range ([`domain`]) around its estimate.

use diaphane_study::analysis::{
    Dataset, Observation, Options, Part, Report, Scale, Unit, VARIABLES, Var, domain, read_csv,
};

fn obs(participant: &str, method: &str, var: Var, x: f64) -> Observation {
    let part = match var {
        Var::DepthError => "depth",
        Var::TextError => "text",
        _ => "shape",
    };
    Observation::one(participant, method, "bunny", part, var, x)
}

/// The report of `values[m]` for method m, one participant per value, in `unit`.
fn report(var: Var, values: &[&[f64]], unit: Unit) -> Report {
    let mut d = Dataset::new(false);
    for (m, xs) in values.iter().enumerate() {
        for (i, x) in xs.iter().enumerate() {
            d.add(&obs(&format!("{m}-{i}"), &format!("m{m}"), var, *x)).unwrap();
        }
    }
    d.report(&Options {
        unit,
        ..Default::default()
    })
    .unwrap()
}

/// What must hold of any report: finite numbers, intervals around their estimates and
/// inside the range, a note wherever a number is missing, no NaN in JSON or table.
fn check(r: &Report, why: &str) {
    let finite = |x: Option<f64>| x.is_none_or(f64::is_finite);
    for s in &r.summaries {
        let var = s.variable;
        let (lo, hi) = domain(var);
        // A geometric mean, exp(mean(ln x)), of times at a bound may round past it.
        let (lo, hi) = (lo - 1e-12 * lo.abs(), hi + 1e-12 * hi.abs());
        assert!(
            [s.estimate, s.sd, s.ci_low, s.ci_high].into_iter().all(finite),
            "{why}: {s:?}"
        );
        match (s.estimate, s.ci_low, s.ci_high) {
            (Some(e), Some(l), Some(h)) => {
                assert!(lo <= l && l <= e && e <= h && h <= hi, "{why}: {s:?}");
            }
            (Some(e), None, None) => {
                assert!(lo <= e && e <= hi, "{why}: {s:?}");
                assert!(s.note.is_some(), "{why}: no interval and no note: {s:?}");
            }
            _ => panic!("{why}: {s:?}"),
        }
    }
    for c in &r.comparisons {
        assert!(
            [c.estimate, c.ci_low, c.ci_high, c.p, c.p_holm, c.hedges_g]
                .into_iter()
                .all(finite),
            "{why}: {c:?}"
        );
        if let (Some(e), Some(l), Some(h)) = (c.estimate, c.ci_low, c.ci_high) {
            assert!(l <= e && e <= h, "{why}: {c:?}");
            let var = c.variable;
            let (lo, hi) = domain(var);
            match var.scale() {
                Scale::Mean => assert!(-(hi - lo) <= l && h <= hi - lo, "{why}: {c:?}"),
                Scale::LogMean => assert!(lo / hi <= l && h <= hi / lo, "{why}: {c:?}"),
                Scale::Rate => assert!(-1.0 <= l && h <= 1.0, "{why}: {c:?}"),
            }
        }
        assert!(c.p.is_some() || c.note.is_some(), "{why}: {c:?}");
        assert!(c.p.is_none_or(|p| (0.0..=1.0).contains(&p)), "{why}: {c:?}");
    }
    for o in &r.omnibus {
        assert!([o.statistic, o.df1, o.df2, o.p].into_iter().all(finite), "{why}: {o:?}");
        assert!(o.p.is_some() || o.note.is_some(), "{why}: {o:?}");
    }
    for m in &r.mixed {
        assert!(finite(m.participant_sd) && finite(m.residual_sd), "{why}: {m:?}");
        for e in &m.effects {
            assert!(
                [e.estimate, e.se, e.ci_low, e.ci_high, e.p]
                    .iter()
                    .all(|x| x.is_finite()),
                "{why}: {m:?}"
            );
        }
        assert!(m.reference.is_some() || m.note.is_some(), "{why}: {m:?}");
    }
    let json = serde_json::to_string(r).unwrap();
    assert!(!json.contains("NaN") && !json.contains("inf"), "{why}: {json}");
    let table = r.table();
    assert!(!table.contains("NaN") && !table.contains("inf"), "{why}: {table}");
}

/// `a` and `b` equal, or for a geometric mean (exp of a log) within rounding.
fn same(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= 1e-12 * b.abs().max(1.0))
}

/// Every variable that is summarised, with values at its range's ends and inside.
fn summarised() -> impl Iterator<Item = Var> {
    Var::ALL.into_iter().filter(|v| *v != Var::TiltError)
}

/// Two values of the variable: its low end (or what stands for it) and one inside.
fn ends(var: Var) -> (f64, f64, f64) {
    let (lo, hi) = domain(var);
    match var.scale() {
        Scale::Rate => (0.0, 1.0, 1.0),
        // Times: the plausible bounds (50 ms, 30 minutes) and a typical one.
        Scale::LogMean => (50.0, 1_800_000.0, 3000.0),
        Scale::Mean => (lo, hi, (lo + hi) / 2.0 + 1.0),
    }
}

#[test]
fn no_data_gives_no_rows_and_no_nan() {
    for unit in [Unit::Participant, Unit::Trial] {
        let r = Dataset::new(false)
            .report(&Options {
                unit,
                ..Default::default()
            })
            .unwrap();
        assert!(r.summaries.is_empty() && r.comparisons.is_empty() && r.omnibus.is_empty() && r.mixed.is_empty());
        check(&r, "empty");
        // A part with trials but none of this variable: no row for it.
        let r = report(Var::AngleError, &[&[10.0]], unit);
        assert!(r.summaries.iter().all(|s| s.variable == Var::AngleError));
        check(&r, "one variable only");
    }
}

#[test]
fn one_value_gives_an_estimate_and_a_reason() {
    for var in summarised() {
        let (lo, hi, mid) = ends(var);
        for unit in [Unit::Participant, Unit::Trial] {
            for x in [lo, hi, mid] {
                let r = report(var, &[&[x], &[mid, mid]], unit);
                let why = format!("{var:?} n = 1 at {x}, {unit:?}");
                check(&r, &why);
                let s = r.summaries.iter().find(|s| s.method == "m0").unwrap();
                assert!(s.n == 1 && same(s.estimate, x), "{why}: {s:?}");
                assert_eq!(s.sd, None, "{why}");
                if var.scale() != Scale::Rate || unit == Unit::Participant {
                    assert_eq!((s.ci_low, s.ci_high), (None, None), "{why}");
                    assert!(s.note.as_deref().unwrap().contains("n = 1"), "{why}: {s:?}");
                } else {
                    // A binomial interval exists for one trial, and stays in [0, 1].
                    assert!(s.ci_low.is_some(), "{why}");
                }
                // One value against two equal ones: no test, and why.
                let c = &r.comparisons[0];
                if var.scale() != Scale::Rate || unit == Unit::Participant {
                    assert!(c.p.is_none() && c.note.is_some(), "{why}: {c:?}");
                }
            }
        }
    }
}

#[test]
fn all_equal_values_have_an_interval_of_no_width() {
    for var in summarised() {
        let (lo, hi, mid) = ends(var);
        for x in [lo, hi, mid] {
            for unit in [Unit::Participant, Unit::Trial] {
                let r = report(var, &[&[x, x, x], &[x, x, x, x]], unit);
                let why = format!("{var:?} all {x}, {unit:?}");
                check(&r, &why);
                for s in &r.summaries {
                    assert!(same(s.estimate, x), "{why}: {s:?}");
                    if var.scale() != Scale::Rate || unit == Unit::Participant {
                        assert!(same(s.ci_low, x) && same(s.ci_high, x), "{why}: {s:?}");
                        assert!(s.note.as_deref().unwrap().contains("same"), "{why}: {s:?}");
                    }
                }
                // Neither group varies: no t test, a note (Newcombe's interval of two
                // rates all 0 or all 1 exists: no difference, p = 1).
                let c = &r.comparisons[0];
                if c.test == "newcombe" {
                    assert_eq!((c.estimate, c.p), (Some(0.0), Some(1.0)), "{why}: {c:?}");
                } else {
                    assert!(c.p.is_none() && c.note.is_some(), "{why}: {c:?}");
                }
                assert!(r.omnibus[0].p.is_some() || r.omnibus[0].note.is_some());
            }
        }
    }
}

#[test]
fn intervals_at_the_bound_are_cut_to_the_range_with_a_note() {
    // Angular errors of 0, 0 and 3 degrees: the t interval of three values reaches
    // below 0 and is cut there; the estimate is the mean.
    for var in [Var::AngleError, Var::AbsTiltError, Var::AbsSlantError] {
        let r = report(var, &[&[0.0, 0.0, 3.0], &[20.0, 22.0, 25.0]], Unit::Participant);
        check(&r, &format!("{var:?} near 0"));
        let s = &r.summaries[0];
        assert_eq!((s.estimate, s.ci_low), (Some(1.0), Some(0.0)), "{s:?}");
        assert!(s.note.as_deref().unwrap().contains("cut to [0, "), "{s:?}");
        let untouched = &r.summaries[1];
        assert!(untouched.note.is_none() && untouched.ci_low.unwrap() > 0.0);
    }
    // At the top: 180, 180, 177.
    let r = report(
        Var::AngleError,
        &[&[180.0, 180.0, 177.0], &[0.0, 1.0, 0.0]],
        Unit::Trial,
    );
    check(&r, "near 180");
    assert_eq!(r.summaries[0].ci_high, Some(180.0));
    // The difference of the two is about 178.7 ± much: cut to [−180, 180] with a note.
    let c = &r.comparisons[0];
    assert_eq!(c.ci_high, Some(180.0), "{c:?}");
    assert!(c.note.as_deref().unwrap().contains("[−180, 180]"), "{c:?}");
    // Two participants' times, 60 ms and 20 minutes: the log-t interval (t = 12.7)
    // would run from 1e-7 ms to 1e11; it is cut to the plausible times.
    let r = report(
        Var::Time,
        &[&[60.0, 1_200_000.0], &[3000.0, 3100.0, 2900.0]],
        Unit::Participant,
    );
    check(&r, "times of two");
    let s = &r.summaries[0];
    assert_eq!((s.ci_low, s.ci_high), (Some(50.0), Some(1_800_000.0)), "{s:?}");
    assert!(s.note.as_deref().unwrap().contains("plausible"), "{s:?}");
    let c = &r.comparisons[0];
    assert!(c.note.as_deref().unwrap().contains("ratio"), "{c:?}");
    // Signed slant error at −90: cut to [−90, 90].
    let r = report(Var::SlantError, &[&[-90.0, -90.0, -84.0]], Unit::Participant);
    check(&r, "slant at −90");
    assert_eq!(r.summaries[0].ci_low, Some(-90.0));
    // Rates at 0 and 1: binomial intervals end at 0 and 1 exactly; participants'
    // proportions' t intervals are cut to [0, 1].
    let r = report(Var::DepthError, &[&[0.0, 0.0, 0.0, 1.0], &[1.0; 5]], Unit::Participant);
    check(&r, "participants' rates");
    assert_eq!(r.summaries[0].ci_low, Some(0.0));
    assert!(r.summaries[0].note.as_deref().unwrap().contains("[0, 1]"));
    assert_eq!(r.summaries[1].ci_high, Some(1.0));
    let r = report(Var::DepthError, &[&[0.0; 4], &[1.0; 5]], Unit::Trial);
    check(&r, "trials' rates");
    assert_eq!(r.summaries[0].ci_low, Some(0.0));
    assert_eq!(r.summaries[1].ci_high, Some(1.0));
}

#[test]
fn values_outside_their_range_are_refused_and_the_ends_taken() {
    let mut d = Dataset::new(false);
    for (var, bad) in [
        (Var::AngleError, -1e-9),
        (Var::AngleError, 180.000_001),
        (Var::AbsTiltError, 181.0),
        (Var::AbsSlantError, 90.5),
        (Var::SlantError, -91.0),
        (Var::TiltError, 270.0),
    ] {
        let e = d.add(&obs("1", "a", var, bad)).unwrap_err();
        assert!(e.0.contains(var.name()) && e.0.contains("must be in"), "{e}");
    }
    for (var, good) in [
        (Var::AngleError, 0.0),
        (Var::AngleError, 180.0),
        (Var::AbsSlantError, 90.0),
        (Var::SlantError, -90.0),
        (Var::TiltError, -180.0),
    ] {
        d.add(&obs("1", "a", var, good)).unwrap();
    }
    // The CSV reader refuses the same, with the line.
    let csv = "participant,method,part,angle_error_deg\n1,a,shape,12\n2,a,shape,-3\n";
    let e = read_csv(csv.as_bytes(), false).err().expect("refused").to_string();
    assert!(e.starts_with("line 3:") && e.contains("[0, 180]"), "{e}");
}

#[test]
fn signed_tilt_is_counted_not_summarised() {
    let csv = "participant,method,part,tilt_error_deg,abs_tilt_error_deg\n\
               1,a,shape,179,179\n1,a,shape,-179,179\n2,a,shape,-180,180\n3,b,shape,5,5\n3,b,shape,,\n";
    let r = read_csv(csv.as_bytes(), false)
        .unwrap()
        .report(&Options::default())
        .unwrap();
    check(&r, "tilt");
    assert!(r.summaries.iter().all(|s| s.variable == Var::AbsTiltError));
    assert!(r.mixed.iter().all(|m| m.variable != Var::TiltError));
    let left = r.left_out.iter().find(|l| l.variable == Var::TiltError).unwrap();
    assert_eq!(left.values, 4);
    // Reversals are large errors in |tilt|: a's participants err by 179° and 180°.
    let a = r.summaries.iter().find(|s| s.method == "a").unwrap();
    assert_eq!(a.estimate, Some(179.5));
    assert!(a.ci_high.unwrap() <= 180.0);
    // The table says it too.
    assert!(r.table().contains("tilt_error_deg"), "{}", r.table());
    // Every part's variables but the signed tilt have a row when they have data.
    assert!(Part::Shape.variables().contains(&Var::TiltError));
    assert_eq!(VARIABLES[Var::TiltError.index()].name, "tilt_error_deg");
}
