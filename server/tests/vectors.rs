//! The design and scoring against the project's reference vectors
//! (`tests/data/stats-vectors.json`, computed independently).

use diaphane::design::williams_one_based;
use diaphane::scoring::wrap_deg;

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
        let scored = diaphane::scoring::score_shape(n(t), n(u)).tilt_error_deg.unwrap();
        assert!((scored - e).abs() < 1e-9, "{case}: scored {scored}");
        assert_eq!(wrap_deg(t - u), e, "{case}");
    }
}
