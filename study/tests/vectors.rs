//! The design and scoring against the project's reference vectors
//! (`tests/data/stats-vectors.json`, computed independently).

use diaphane_study::design::williams_one_based;
use diaphane_study::scoring::wrap_deg;

fn vectors() -> serde_json::Value {
    serde_json::from_str(include_str!("data/stats-vectors.json")).unwrap()
}

#[test]
fn williams_squares_match_the_vectors() {
    let v = vectors();
    let squares = v["williams"].as_object().unwrap();
    assert!(squares.len() >= 4);
    for (n, rows) in squares {
        let expected: Vec<Vec<usize>> = serde_json::from_value(rows.clone()).unwrap();
        assert_eq!(williams_one_based(n.parse().unwrap()).unwrap(), expected, "n = {n}");
    }
}

#[test]
fn tilt_errors_match_the_vectors() {
    for case in vectors()["angles"].as_array().unwrap() {
        let (t, u, e) = (
            case["tilt_true"].as_f64().unwrap(),
            case["tilt_user"].as_f64().unwrap(),
            case["tilt_error"].as_f64().unwrap(),
        );
        // Through the scorer: normals with slant 40° at the two tilts.
        let n = |tilt: f64| {
            let (s, t) = (40f64.to_radians(), tilt.to_radians());
            [s.sin() * t.cos(), s.sin() * t.sin(), s.cos()]
        };
        let scored = diaphane_study::scoring::score_shape(n(t), n(u)).tilt_error_deg.unwrap();
        assert!((scored - e).abs() < 1e-9, "{case}: scored {scored}");
        assert_eq!(wrap_deg(t - u), e, "{case}");
    }
}

use diaphane_study::stats::{self, RateInterval};

fn close(a: f64, b: f64, what: &str) {
    assert!((a - b).abs() <= 1e-9 * (1.0 + b.abs()), "{what}: {a} vs {b}");
}

#[test]
fn proportion_intervals_match_the_vectors() {
    let v = vectors();
    let c = v["confidence"].as_f64().unwrap();
    let cases = v["proportion_intervals"].as_array().unwrap();
    assert!(cases.len() >= 8);
    for case in cases {
        let (x, n) = (case["x"].as_u64().unwrap(), case["n"].as_u64().unwrap());
        for (kind, key) in [
            (RateInterval::Wilson, "wilson"),
            (RateInterval::AdjustedWald, "adjusted_wald"),
            (RateInterval::ClopperPearson, "clopper_pearson"),
        ] {
            let i = stats::proportion(x, n, c, kind).unwrap();
            close(i.low, case[key][0].as_f64().unwrap(), &format!("{key} {x}/{n} low"));
            close(i.high, case[key][1].as_f64().unwrap(), &format!("{key} {x}/{n} high"));
        }
    }
    close(stats::z_quantile(0.975), v["z"].as_f64().unwrap(), "z");
}

fn floats(v: &serde_json::Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn welch_newcombe_geometric_means_and_holm_match_the_vectors() {
    let v = vectors();
    let c = v["confidence"].as_f64().unwrap();
    for case in v["welch"].as_array().unwrap() {
        let w = stats::welch(&floats(&case["a"]), &floats(&case["b"]), c).unwrap();
        close(w.estimate, case["diff"].as_f64().unwrap(), "welch diff");
        close(w.df, case["df"].as_f64().unwrap(), "welch df");
        close(w.statistic, case["t"].as_f64().unwrap(), "welch t");
        close(w.p, case["p"].as_f64().unwrap(), "welch p");
        close(w.low, case["ci"][0].as_f64().unwrap(), "welch ci low");
        close(w.high, case["ci"][1].as_f64().unwrap(), "welch ci high");
    }
    for case in v["newcombe"].as_array().unwrap() {
        let u = |k: &str| case[k].as_u64().unwrap();
        let d = stats::newcombe(u("x1"), u("n1"), u("x2"), u("n2"), c).unwrap();
        close(d.estimate, case["diff"].as_f64().unwrap(), "newcombe diff");
        close(d.low, case["ci"][0].as_f64().unwrap(), "newcombe low");
        close(d.high, case["ci"][1].as_f64().unwrap(), "newcombe high");
    }
    for case in v["geometric_mean_time"].as_array().unwrap() {
        let g = stats::geometric_mean_t(&floats(&case["times_ms"]), c).unwrap();
        close(g.estimate, case["geometric_mean"].as_f64().unwrap(), "geometric mean");
        close(g.low, case["ci"][0].as_f64().unwrap(), "gm low");
        close(g.high, case["ci"][1].as_f64().unwrap(), "gm high");
    }
    for case in v["holm"].as_array().unwrap() {
        let h = stats::holm(&floats(&case["p"]));
        for (a, b) in h.iter().zip(floats(&case["holm"])) {
            close(*a, b, "holm");
        }
    }
}
