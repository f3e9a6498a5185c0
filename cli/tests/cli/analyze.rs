//! `analyze`: a trials CSV into the documented JSON, and the exclusion rules.

use super::*;

/// Two methods, a shape part with angle errors and times, a depth part with rates;
/// `ghosting` has one depth trial only, a practice row and an excluded row that must not count.
pub(crate) const TRIALS: &str = "participant,method,model,part,practice,excluded,time_ms,angle_error_deg,depth_error\r\n\
1,classic,bunny,shape,0,0,1000,10,\r\n\
1,classic,bunny,shape,0,0,2000,20,\r\n\
2,classic,adk,shape,0,0,4000,30,\r\n\
3,ghosting,bunny,shape,0,0,3000,5,\r\n\
3,ghosting,adk,shape,0,0,3000,7,\r\n\
3,ghosting,adk,shape,1,0,100,90,\r\n\
4,ghosting,adk,shape,0,1,100,90,\r\n\
1,classic,bunny,depth,0,0,1500,,1\r\n\
2,classic,adk,depth,0,0,1500,,0\r\n\
3,ghosting,bunny,depth,0,0,2500,,0\r\n";

#[test]
pub(crate) fn analyze_reads_a_trials_csv_into_the_documented_json() {
    let tmp = tempfile::tempdir().unwrap();
    let file = write(tmp.path(), "trials.csv", TRIALS);
    // Participant level, the default: one value per participant.
    let r = analyze_json(&[file.to_str().unwrap()]);
    assert_eq!(r["unit"], "participant");
    // What it prints is the library's report of the file, which the dashboard shows
    // (server/tests/it/admin.rs checks the dashboard against the library).
    let library = diaphane_study::analysis::read_csv_bytes(TRIALS.as_bytes(), false)
        .unwrap()
        .report(&Default::default())
        .unwrap();
    assert_eq!(
        r,
        serde_json::to_value(&library).unwrap(),
        "diaphane analyze = the analysis library"
    );
    let angle = r["summaries"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["variable"] == "angle_error_deg" && s["method"] == "classic" && s["model"].is_null())
        .unwrap();
    // Participant 1's trials 10 and 20 average 15, participant 2 has 30.
    assert_eq!(
        (
            angle["n"].as_u64(),
            angle["trials"].as_u64(),
            angle["estimate"].as_f64()
        ),
        (Some(2), Some(3), Some(22.5))
    );
    let c = r["comparisons"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["variable"] == "angle_error_deg")
        .unwrap();
    assert_eq!(
        (c["n_a"].as_u64(), c["n_b"].as_u64(), c["test"].as_str()),
        (Some(2), Some(1), Some("welch"))
    );
    assert!(c["p"].is_null(), "one ghosting participant: no test, {c}");
    assert!(
        r["mixed"]
            .as_array()
            .unwrap()
            .iter()
            .any(|m| m["variable"] == "angle_error_deg")
    );
    let o = diaphane(&["analyze", file.to_str().unwrap()]);
    assert!(o.status.success());
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.starts_with("8 trials; unit: participant-level (n = participants)") && table.contains("mixed models"),
        "{table}"
    );
    let o = diaphane(&["analyze", file.to_str().unwrap(), "--unit", "everyone"]);
    assert!(
        !o.status.success() && stderr(&o).contains("participant"),
        "{}",
        stderr(&o)
    );

    // Trial level: every trial counted, as the thesis did.
    let o = diaphane(&["analyze", file.to_str().unwrap(), "--format", "json", "--unit", "trial"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(r["unit"], "trial");
    assert_eq!(r["confidence"], 0.95);
    assert_eq!(r["trials"], 8, "practice and excluded rows left out");
    let summaries = r["summaries"].as_array().unwrap();
    let find = |part: &str, variable: &str, method: &str| {
        summaries
            .iter()
            .find(|s| s["part"] == part && s["variable"] == variable && s["method"] == method && s["model"].is_null())
            .unwrap_or_else(|| panic!("{part} {variable} {method}"))
    };
    let angle = find("shape", "angle_error_deg", "classic");
    for key in [
        "part", "variable", "method", "model", "n", "estimate", "ci_low", "ci_high", "interval", "note",
    ] {
        assert!(angle.get(key).is_some(), "{key} in {angle}");
    }
    assert_eq!((angle["n"].as_u64(), angle["estimate"].as_f64()), (Some(3), Some(20.0)));
    assert_eq!(angle["interval"], "t");
    // t(0.975, 2) = 4.302653, sd = 10: half-width 24.8414.
    assert!((angle["ci_high"].as_f64().unwrap() - (20.0 + 4.302_652_729_911_275 * 10.0 / 3f64.sqrt())).abs() < 1e-9);
    let time = find("shape", "time_ms", "classic");
    assert_eq!(time["interval"], "log-t");
    assert!(
        (time["estimate"].as_f64().unwrap() - 2000.0).abs() < 1e-9,
        "geometric mean of 1000, 2000, 4000"
    );
    let depth = find("depth", "depth_error", "ghosting");
    assert_eq!((depth["n"].as_u64(), depth["estimate"].as_f64()), (Some(1), Some(0.0)));
    assert_eq!(
        (depth["ci_low"].as_f64(), depth["interval"].as_str()),
        (Some(0.0), Some("adjusted-wald"))
    );
    let comparisons = r["comparisons"].as_array().unwrap();
    let c = comparisons.iter().find(|c| c["variable"] == "angle_error_deg").unwrap();
    assert_eq!(
        (c["a"].as_str(), c["b"].as_str(), c["test"].as_str()),
        (Some("classic"), Some("ghosting"), Some("welch"))
    );
    assert_eq!(c["estimate"].as_f64(), Some(14.0));
    assert_eq!(c["p_holm"], c["p"], "one pair: Holm changes nothing");
    let t = comparisons
        .iter()
        .find(|c| c["variable"] == "time_ms" && c["part"] == "shape")
        .unwrap();
    assert_eq!(t["test"], "welch-log");
    assert!(
        (t["estimate"].as_f64().unwrap() - 2000.0 / 3000.0).abs() < 1e-9,
        "a ratio of geometric means"
    );
    // Ghosting's times do not vary: Welch on logs cannot be computed, and says why.
    let d = comparisons
        .iter()
        .find(|c| c["variable"] == "time_ms" && c["part"] == "depth")
        .unwrap();
    assert!(d["p"].is_null() && d["note"].as_str().unwrap().contains("n = 1"), "{d}");
    assert!(!String::from_utf8_lossy(&o.stdout).contains("NaN"));

    let r = analyze_json(&[
        file.to_str().unwrap(),
        "--rate-interval",
        "clopper-pearson",
        "--by-model",
        "--confidence",
        "0.9",
        "--unit",
        "trial",
    ]);
    assert_eq!(r["confidence"], 0.9);
    let by_model: Vec<&serde_json::Value> = r["summaries"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["model"] == "adk")
        .collect();
    assert!(!by_model.is_empty());
    assert!(
        r["summaries"]
            .as_array()
            .unwrap()
            .iter()
            .any(|s| s["interval"] == "clopper-pearson")
    );

    let o = diaphane(&["analyze", file.to_str().unwrap(), "--unit", "trial"]);
    assert!(o.status.success());
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.starts_with("8 trials; unit: trial-level") && table.contains("classic vs ghosting"),
        "{table}"
    );

    let bad = write(
        tmp.path(),
        "bad.csv",
        "participant,method,part,depth_error\r\n1,a,depth,0\r\n1,a,depth,2\r\n",
    );
    let o = diaphane(&["analyze", bad.to_str().unwrap()]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("line 3: depth_error must be 0 or 1, got 2"),
        "{}",
        stderr(&o)
    );
    let o = diaphane(&["analyze", file.to_str().unwrap(), "--confidence", "1.5"]);
    assert!(
        !o.status.success() && stderr(&o).contains("confidence"),
        "{}",
        stderr(&o)
    );
    let o = diaphane(&["analyze", tmp.path().join("none.csv").to_str().unwrap()]);
    assert!(!o.status.success() && stderr(&o).contains("none.csv"), "{}", stderr(&o));
}

/// The CSV of a study with attention checks and a hidden page: `analyze` leaves checks
/// and spoilt times out by itself, and `--exclusion-rules` leaves out exactly the
/// participants the rules name, with the counts.
pub(crate) const QUALITY_TRIALS: &str = "participant,method,model,part,practice,attention_check,attention_failed,time_ms,timing_invalid,hidden_ms,focus_losses,angle_error_deg\r\n\
1,classic,bunny,shape,0,0,,1000,0,0,0,10\r\n\
1,classic,bunny,shape,0,1,1,400,0,0,0,45\r\n\
2,classic,bunny,shape,0,0,,3000,0,0,0,30\r\n\
2,classic,bunny,shape,0,0,,90000,1,60000,1,20\r\n\
2,classic,bunny,shape,0,1,0,2000,0,0,0,3\r\n\
3,classic,bunny,shape,0,0,,2000,0,0,0,40\r\n";

#[test]
pub(crate) fn analyze_applies_the_exclusion_rules_and_reports_them() {
    let tmp = tempfile::tempdir().unwrap();
    let file = write(tmp.path(), "trials.csv", QUALITY_TRIALS);
    let summary = |r: &serde_json::Value, variable: &str| {
        r["summaries"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["variable"] == variable && s["model"].is_null())
            .unwrap()
            .clone()
    };
    let r = analyze_json(&[file.to_str().unwrap(), "--unit", "trial"]);
    assert_eq!(r["trials"], 4, "the two checks are left out");
    assert_eq!(summary(&r, "angle_error_deg")["n"], 4);
    assert_eq!(
        summary(&r, "time_ms")["n"],
        3,
        "the hidden page's time is left out, its answer kept"
    );
    assert!(r.get("exclusions").is_none());

    let rules = r#"{"failed_checks_at_least": 1, "hidden_above_ms": 30000}"#;
    let r = analyze_json(&[file.to_str().unwrap(), "--unit", "trial", "--exclusion-rules", rules]);
    let named: Vec<&str> = r["exclusions"]["excluded"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e[0].as_str().unwrap())
        .collect();
    assert_eq!(named, ["1", "2"], "1 failed a check, 2 hid the page for a minute");
    assert_eq!(r["exclusions"]["participants"], 3);
    assert_eq!(r["trials"], 1, "only participant 3 is left");
    // The same rules from a file, as a table.
    let path = write(tmp.path(), "rules.json", rules);
    let o = diaphane(&[
        "analyze",
        file.to_str().unwrap(),
        "--exclusion-rules",
        path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("2 of 3 participants named by the rules, 2 of them left out below; per rule:"),
        "{table}"
    );
    assert!(
        table.contains("participant 1: exclusion rule: failed 1 of 1 attention checks"),
        "{table}"
    );
    // An experimenter restored participant 1: named by the rules, yet kept in, as the
    // dashboard keeps them.
    let people = write(
        tmp.path(),
        "participants.csv",
        "participant,state,screen_width,screen_height,kept_despite_rules\r\n\
         1,finished,1280,800,1\r\n2,finished,1280,800,0\r\n3,finished,1280,800,0\r\n",
    );
    let r = analyze_json(&[
        file.to_str().unwrap(),
        "--unit",
        "trial",
        "--exclusion-rules",
        rules,
        "--participants",
        people.to_str().unwrap(),
    ]);
    assert_eq!(
        r["exclusions"]["excluded"].as_array().unwrap().len(),
        2,
        "both still named"
    );
    assert_eq!(r["exclusions"]["kept_despite_rules"], serde_json::json!(["1"]));
    assert_eq!(r["exclusions"]["left_out"], serde_json::json!(["2"]));
    assert_eq!(r["trials"], 2, "participants 1 and 3 are left");
    let o = diaphane(&[
        "analyze",
        file.to_str().unwrap(),
        "--exclusion-rules",
        rules,
        "--participants",
        people.to_str().unwrap(),
    ]);
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(
        table.contains("2 of 3 participants named by the rules, 1 of them left out below (1 kept"),
        "{table}"
    );
    assert!(table.contains("(kept: restored by an experimenter)"), "{table}");
    // The screen rule needs the screens; bad rules are refused with the reason.
    let o = diaphane(&[
        "analyze",
        file.to_str().unwrap(),
        "--exclusion-rules",
        r#"{"screen_below_minimum": true}"#,
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("--participants"),
        "{}",
        stderr(&o)
    );
    let o = diaphane(&[
        "analyze",
        file.to_str().unwrap(),
        "--exclusion-rules",
        r#"{"failed_checks_at_least": 0}"#,
    ]);
    assert!(
        !o.status.success() && stderr(&o).contains("failed_checks_at_least"),
        "{}",
        stderr(&o)
    );
}
