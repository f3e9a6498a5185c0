//! `generate`, `study …`, `latin-square`, `export …` and `stimuli gc`.

use super::*;

pub(crate) const SMALL: &[&str] = &[
    "generate",
    "--model",
    "models/bunny.obj",
    "--views",
    "1",
    "--gauges",
    "2",
    "--label-pairs",
    "1",
    "--seed",
    "9",
    // Two 22 px labels side by side, each wholly over the bunny, need room: at 192 px
    // there is none.
    "--size",
    "256",
];

/// A temporary directory holding the SMALL package (slug `small`) in `pkg/`, imported
/// into a SQLite database there: the directory, the database URL and the package.
fn small_study_imported() -> (tempfile::TempDir, String, PathBuf) {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let pkg = tmp.path().join("pkg");
    let mut args = SMALL.to_vec();
    args.extend(["--slug", "small", "--out", pkg.to_str().unwrap()]);
    let o = diaphane(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = diaphane(&["study", "import", pkg.to_str().unwrap(), "--database", &db]);
    assert!(o.status.success(), "{}", stderr(&o));
    (tmp, db, pkg)
}

#[test]
pub(crate) fn generate_writes_a_package_and_never_overwrites_one_unasked() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("pkg");
    let mut args = SMALL.to_vec();
    args.extend(["--out", out.to_str().unwrap()]);
    let o = diaphane(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(
            "1 shape scenes (4 gauge points), 1 depth scenes, 1 text trials (fresh text task, 1 scenes of its own), \
             3 practice scenes"
        ),
        "{stdout}"
    );
    let first = std::fs::read(out.join("study.json")).unwrap();
    let p: serde_json::Value = serde_json::from_slice(&first).unwrap();
    assert_eq!(p["format"], "diaphane-study/1");
    assert_eq!(p["scenes"][0]["gaugePosition"].as_array().unwrap().len(), 2);

    let again = diaphane(&args);
    assert!(!again.status.success());
    assert!(stderr(&again).contains("pass --force"), "{}", stderr(&again));
    assert_eq!(std::fs::read(out.join("study.json")).unwrap(), first);
}

#[test]
pub(crate) fn generated_images_are_identical_on_a_rerun_and_cover_every_method() {
    let tmp = tempfile::tempdir().unwrap();
    let dirs = [tmp.path().join("a"), tmp.path().join("b")];
    for d in &dirs {
        let mut args = SMALL.to_vec();
        args.extend(["--images", "--reference", "--out", d.to_str().unwrap()]);
        let o = diaphane(&args);
        assert!(o.status.success(), "{}", stderr(&o));
    }
    let files = files_under(&dirs[0]);
    assert_eq!(files, files_under(&dirs[1]));
    for f in &files {
        let same = std::fs::read(dirs[0].join(f)).unwrap() == std::fs::read(dirs[1].join(f)).unwrap();
        assert!(same, "{} differs between two runs", f.display());
    }
    let p: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dirs[0].join("study.json")).unwrap()).unwrap();
    for s in p["scenes"].as_array().unwrap() {
        let methods = s["methods"].as_object().unwrap();
        assert_eq!(methods.len(), 4, "{}", s["id"]);
        for path in methods.values() {
            assert!(dirs[0].join(path.as_str().unwrap()).is_file(), "{path}");
        }
        assert!(dirs[0].join(s["normalMap"].as_str().unwrap()).is_file());
    }
    // Manifests of a package carry no timings (they would differ on every run).
    let m: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dirs[0].join("images/practice-depth/ghosting/manifest.json")).unwrap(),
    )
    .unwrap();
    assert!(
        m["timings_ms"].as_object().is_none_or(|t| t.is_empty()),
        "{}",
        m["timings_ms"]
    );
}

#[test]
pub(crate) fn a_package_imports_exports_and_refuses_a_changed_model() {
    let tmp = tempfile::tempdir().unwrap();
    let pkg = tmp.path().join("pkg");
    let mut args = SMALL.to_vec();
    args.extend(["--slug", "bunny-small", "--out", pkg.to_str().unwrap()]);
    assert!(diaphane(&args).status.success());
    let db = format!("sqlite://{}/db/diaphane.db", tmp.path().display());

    // A package whose model hash does not match the file on disk is refused.
    let text = std::fs::read_to_string(pkg.join("study.json")).unwrap();
    let mut doc: serde_json::Value = serde_json::from_str(&text).unwrap();
    doc["models"][0]["blake3"] = "0".repeat(64).into();
    let bad = write(tmp.path(), "changed.json", &doc.to_string());
    let o = diaphane(&["study", "import", bad.to_str().unwrap(), "--database", &db]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("not the file this package was made from"),
        "{}",
        stderr(&o)
    );

    let o = diaphane(&["study", "import", pkg.to_str().unwrap(), "--database", &db]);
    assert!(o.status.success(), "{}", stderr(&o));
    let o = diaphane(&["study", "list", "--database", &db]);
    let listed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(listed.lines().count(), 1, "{listed}");
    // Shape, depth, the text task's own scene, and the practice shape, depth and text.
    assert!(listed.starts_with("bunny-small\tdraft\t6 scenes"), "{listed}");

    let out = tmp.path().join("exported");
    let o = diaphane(&[
        "study",
        "export",
        "bunny-small",
        "--out",
        out.to_str().unwrap(),
        "--database",
        &db,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read_to_string(out.join("study.json")).unwrap(), text);

    let o = diaphane(&[
        "study",
        "export",
        "missing",
        "--out",
        out.to_str().unwrap(),
        "--database",
        &db,
    ]);
    assert!(!o.status.success());
    assert!(
        stderr(&o).contains("no study with the slug \"missing\""),
        "{}",
        stderr(&o)
    );
}

#[test]
pub(crate) fn bad_recipes_say_what_is_wrong() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("pkg");
    for (recipe, expected) in [
        (
            r#"{"models": ["models/bunny.obj"], "fairness": {"margin": 3}}"#,
            "fairness",
        ),
        (
            r#"{"models": ["models/bunny.obj"], "views": 0}"#,
            "views must be in 1..=",
        ),
        (r#"{"models": ["../secret.obj"]}"#, "without `..`"),
        (
            r#"{"models": ["models/bunny.obj"], "fairness": {"max_slant_deg": 90}}"#,
            "max_slant_deg",
        ),
        (r#"{"models": []}"#, "models"),
    ] {
        let file = write(tmp.path(), "recipe.json", recipe);
        let o = diaphane(&[
            "generate",
            "--recipe",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(!o.status.success(), "{recipe}");
        assert!(stderr(&o).contains(expected), "{recipe}: {}", stderr(&o));
        assert!(!out.join("study.json").exists());
    }
}

#[test]
pub(crate) fn the_committed_demo_packages_are_what_their_recipes_generate() {
    diaphane_testkit::ensure_models();
    for demo in ["demo", "demo-cs"] {
        let tmp = tempfile::tempdir().unwrap();
        let out = tmp.path().join(demo);
        let recipe = format!("studies/{demo}/recipe.json");
        let o = diaphane(&["generate", "--recipe", &recipe, "--out", out.to_str().unwrap()]);
        assert!(o.status.success(), "{}", stderr(&o));
        let made = std::fs::read_to_string(out.join("study.json")).unwrap();
        let committed = std::fs::read_to_string(repo().join(format!("studies/{demo}/study.json"))).unwrap();
        assert!(
            made == committed,
            "studies/{demo}/study.json is stale: run `diaphane generate --recipe {recipe} --out studies/{demo} --force`"
        );
    }
}

#[test]
pub(crate) fn latin_square_prints_the_williams_rows() {
    let o = diaphane(&["latin-square", "4"]);
    assert!(o.status.success());
    assert_eq!(
        String::from_utf8_lossy(&o.stdout).trim(),
        "[[1,2,4,3],[2,3,1,4],[3,4,2,1],[4,1,3,2]]"
    );
    let o = diaphane(&["latin-square", "3"]);
    let rows: Vec<Vec<usize>> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rows.len(), 6, "odd n: the square and its mirror");
    let o = diaphane(&["latin-square", "0"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("1..=64"), "{}", stderr(&o));
}

#[test]
pub(crate) fn a_study_is_shown_configured_and_prerendered() {
    let (tmp, db, pkg) = small_study_imported();
    // Importing the same package again with --skip-existing succeeds and changes nothing.
    let o = diaphane(&[
        "study",
        "import",
        pkg.to_str().unwrap(),
        "--skip-existing",
        "--database",
        &db,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("already imported"));

    let o = diaphane(&["study", "show", "small", "--database", &db]);
    let shown = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{}", stderr(&o));
    for expected in [
        "small (draft)",
        "2 rows × 4 methods = 8 cells",
        "shape: 2 [2]",
        "depth: 1 [1]",
        "text: 1 [1]",
    ] {
        assert!(shown.contains(expected), "{expected:?} in:\n{shown}");
    }
    let o = diaphane(&["study", "set", "small", "--redirect-url", "ftp://x", "--database", &db]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("https://"), "{}", stderr(&o));
    let o = diaphane(&[
        "study",
        "set",
        "small",
        "--completion-code",
        "C0DE-42",
        "--redirect-url",
        "https://example.org/done",
        "--database",
        &db,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let shown = String::from_utf8_lossy(&diaphane(&["study", "show", "small", "--database", &db]).stdout).into_owned();
    assert!(
        shown.contains("completion code: C0DE-42; redirect: https://example.org/done"),
        "{shown}"
    );

    let cache = tmp.path().join("cache");
    let prerender = || {
        diaphane(&[
            "study",
            "prerender",
            "small",
            "--reference",
            "--cache",
            cache.to_str().unwrap(),
            "--database",
            &db,
        ])
    };
    let o = prerender();
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).into_owned();
    // Four methods × (shape, depth, text, and their practice scenes) = 24 distinct stimuli.
    assert!(
        out.contains("[24/24]") && out.contains("24 stimuli of \"small\" ready"),
        "{out}"
    );
    // Each stimulus with the manifest of its render beside it.
    let files: Vec<_> = std::fs::read_dir(&cache).unwrap().map(|e| e.unwrap().path()).collect();
    let with = |ext: &str| files.iter().filter(|p| p.extension().is_some_and(|e| e == ext)).count();
    assert_eq!((with("png"), with("json"), files.len()), (24, 24, 48));
    let again = String::from_utf8_lossy(&prerender().stdout).into_owned();
    assert_eq!(again.matches("(cached)").count(), 24, "{again}");
}

#[test]
pub(crate) fn export_writes_csv_files_whole_or_not_at_all() {
    let (tmp, db, _) = small_study_imported();
    let file = tmp.path().join("trials.csv");
    let o = diaphane(&[
        "export",
        "trials",
        "--study",
        "small",
        "--out",
        file.to_str().unwrap(),
        "--database",
        &db,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = std::fs::read_to_string(&file).unwrap();
    assert!(
        text.starts_with("study,participant,external_id,method,model,part,trial,"),
        "{text}"
    );
    assert_eq!(text.matches("\r\n").count(), 1, "a header and no trials yet");
    let missing = tmp.path().join("none.csv");
    let o = diaphane(&[
        "export",
        "participants",
        "--study",
        "nope",
        "--out",
        missing.to_str().unwrap(),
        "--database",
        &db,
    ]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("no such study"), "{}", stderr(&o));
    assert!(!missing.exists());
    assert_eq!(
        std::fs::read_dir(tmp.path())
            .unwrap()
            .filter(|e| e.as_ref().unwrap().file_name().to_string_lossy().contains(".tmp"))
            .count(),
        0
    );
}

/// `stimuli gc` reports what no study refers to and deletes only with --delete; the
/// `postgres` store on SQLite is refused with the reason.
#[test]
pub(crate) fn stimuli_gc_reports_before_it_deletes() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}", tmp.path().join("db.sqlite").display());
    let cache = tmp.path().join("stimuli");
    std::fs::create_dir_all(&cache).unwrap();
    // A stray stimulus: a whole PNG under a hash no study shows.
    let mut png = std::io::Cursor::new(Vec::new());
    image::RgbaImage::from_pixel(1, 1, image::Rgba([1, 2, 3, 255]))
        .write_to(&mut png, image::ImageFormat::Png)
        .unwrap();
    let stray = cache.join(format!("{}.png", "e".repeat(64)));
    std::fs::write(&stray, png.into_inner()).unwrap();
    let gc = |extra: &[&str]| {
        let mut args = vec!["stimuli", "gc", "--database", &db, "--cache", cache.to_str().unwrap()];
        args.extend_from_slice(extra);
        diaphane(&args)
    };
    let o = gc(&[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        out.contains("1 (0.0 MiB) referred to by none") && out.contains("nothing deleted"),
        "{out}"
    );
    assert!(stray.exists());
    let o = gc(&["--delete"]);
    assert!(
        o.status.success() && String::from_utf8_lossy(&o.stdout).contains("deleted 1"),
        "{}",
        stderr(&o)
    );
    assert!(!stray.exists());
    let o = gc(&["--stimulus-store", "postgres"]);
    assert!(!o.status.success() && stderr(&o).contains("SQLite"), "{}", stderr(&o));
}
