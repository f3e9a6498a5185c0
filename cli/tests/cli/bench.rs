//! `bench accuracy` and `bench studio`.

use super::*;

#[test]
pub(crate) fn bench_accuracy_measures_every_budget_against_the_complete_render() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("acc");
    let o = diaphane(&[
        "bench",
        "accuracy",
        "--scenes",
        "examples/scenes/shared-face.json,examples/scenes/bunny-minimal.json",
        "--methods",
        "classic,opaque",
        "--size",
        "64",
        "--repeat",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let csv = std::fs::read_to_string(out.join("accuracy.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv.lines().skip(1).map(|l| l.split(',').collect()).collect();
    let col = |name: &str| csv.lines().next().unwrap().split(',').position(|c| c == name).unwrap();
    for scene in ["shared-face", "bunny-minimal"] {
        let classic: Vec<&Vec<&str>> = rows.iter().filter(|r| r[0] == scene && r[1] == "classic").collect();
        assert!(classic.len() >= 2, "{scene}: budgets 1 … depth complexity");
        let last = classic.last().unwrap();
        assert_eq!(last[col("complete")], "1");
        assert_eq!(last[col("mean_abs_error")], "0", "the complete render is the reference");
        assert_eq!(last[col("psnr_db")], "", "identical: no finite PSNR");
        let first = classic.first().unwrap();
        assert_eq!(first[col("budget")], "1");
        assert!(
            first[col("mean_abs_error")].parse::<f64>().unwrap() > 0.0,
            "{scene}: one layer is not all of them"
        );
        assert!(["gpu-timestamps", "wall"].contains(&first[col("timing")]));
    }
    // Both strategies where the adapter has fragment lists: the same image at every
    // budget (they are exact to the bit), at their own cost.
    let strategies: std::collections::BTreeSet<&str> = rows.iter().map(|r| r[col("strategy")]).collect();
    if strategies.len() == 2 {
        for r in rows.iter().filter(|r| r[col("strategy")] == "gpu-depth-peeling") {
            let twin = rows
                .iter()
                .find(|t| {
                    t[col("strategy")] == "gpu-fragment-list"
                        && (t[0], t[1], t[col("budget")]) == (r[0], r[1], r[col("budget")])
                })
                .unwrap_or_else(|| panic!("no fragment-list row for {r:?}"));
            for c in [
                "mean_abs_error",
                "max_abs_error",
                "pixels_off_pct",
                "layers",
                "complete",
            ] {
                assert_eq!(twin[col(c)], r[col(c)], "{c} of {r:?}");
            }
        }
    } else {
        assert_eq!(strategies.into_iter().collect::<Vec<_>>(), ["gpu-depth-peeling"]);
    }
    let md = std::fs::read_to_string(out.join("accuracy.md")).unwrap();
    assert!(
        md.contains("| shared-face | classic |") && md.contains("| bunny-minimal | opaque |"),
        "{md}"
    );
    let svg = std::fs::read_to_string(out.join("accuracy-classic.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("shared-face"));
    let o = diaphane(&[
        "bench",
        "accuracy",
        "--methods",
        "sepia",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("no method \"sepia\""),
        "{}",
        stderr(&o)
    );
}

#[test]
pub(crate) fn bench_studio_reports_frames_a_second_for_each_case() {
    let tmp = tempfile::tempdir().unwrap();
    let json = tmp.path().join("studio.json");
    let o = diaphane(&[
        "bench",
        "studio",
        "--models",
        "models/bunny.obj",
        "--methods",
        "classic,ghosting",
        "--sizes",
        "48",
        "--frames",
        "2",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let cases: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    let cases = cases.as_array().unwrap();
    assert_eq!(cases.len(), 2);
    for c in cases {
        assert!(c["frames_per_s"].as_f64().unwrap() > 0.0, "{c}");
        assert!(c["p50_ms"].as_f64().unwrap() <= c["p95_ms"].as_f64().unwrap(), "{c}");
    }
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("| models/bunny.obj | classic | 48² |"), "{out}");
    let bad = diaphane(&["bench", "studio", "--frames", "0"]);
    assert!(!bad.status.success());
}
