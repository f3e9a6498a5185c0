//! The `diaphane` binary as a person uses it: files written, errors printed.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn diaphane(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_diaphane"))
        .args(args)
        .current_dir(repo())
        .env("RUST_LOG", "error")
        .output()
        .expect("the binary runs")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const MINIMAL: &str = r#"{"model": "models/bunny.obj", "size": [512, 512],
 "camera": {"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15},
 "layers": {"max": 16}}"#;

/// On a machine with no desktop session (a server, CI), starting the renderer prints
/// nothing that reads as a failure: OpenGL's EGL used to probe for a Wayland display
/// and libwayland printed "error: XDG_RUNTIME_DIR is invalid or not set" on every
/// command that made an adapter.
#[test]
fn the_renderer_starts_without_a_desktop_session_and_prints_no_error() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write(tmp.path(), "bunny.json", MINIMAL);
    let out = tmp.path().join("out");
    for args in [
        vec!["render", spec.to_str().unwrap(), "--out", out.to_str().unwrap()],
        vec!["adapters"],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_diaphane"))
            .args(&args)
            .current_dir(repo())
            .env_remove("XDG_RUNTIME_DIR")
            .env_remove("WAYLAND_DISPLAY")
            .env_remove("RUST_LOG")
            .output()
            .expect("the binary runs");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{args:?}: {stderr}");
        assert!(!stderr.to_lowercase().contains("error"), "{args:?} printed: {stderr}");
    }
    assert!(out.join("manifest.json").is_file());
}

#[test]
fn render_writes_the_whole_stack_and_a_manifest_that_describes_it() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write(tmp.path(), "bunny.json", MINIMAL);
    let out = tmp.path().join("out");
    let o = diaphane(&["render", spec.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["width"], 512);
    assert_eq!(m["height"], 512);
    for key in ["model_matrix", "view_matrix", "projection_matrix"] {
        assert_eq!(m[key].as_array().unwrap().len(), 16, "{key}");
    }
    assert!(m["near"].as_f64().unwrap() < m["far"].as_f64().unwrap());
    assert_eq!(m["renderer_version"], env!("CARGO_PKG_VERSION"));
    assert_eq!(m["scene_hash"].as_str().unwrap().len(), 64);
    // `auto`: fragment lists where the adapter has primitive_index (lavapipe does),
    // else depth peeling with the reason beside it.
    match m["renderer"]["strategy"].as_str().unwrap() {
        "gpu-fragment-list" => assert!(m["renderer"].get("strategy_note").is_none()),
        "gpu-depth-peeling" => assert!(m["renderer"]["strategy_note"].is_string()),
        other => panic!("unexpected strategy {other}"),
    }
    assert!(m["timings_ms"]["encode"].as_f64().unwrap() > 0.0);
    assert!(m["timings_ms"]["layers"].as_f64().unwrap() > 0.0);
    let stats = &m["layer_stats"];
    assert_eq!(stats["budget"], 16);
    assert_eq!(stats["complete"], true);
    let layers = m["layers"].as_array().unwrap();
    assert_eq!(layers.len() as u64, stats["rendered"].as_u64().unwrap());
    assert!(layers.len() >= 2);
    // The scene in the manifest has every default filled in.
    assert_eq!(m["scene"]["material"]["opacity"], 0.5);
    assert_eq!(m["scene"]["background"], serde_json::json!([1.0, 1.0, 1.0, 1.0]));

    let composite = image::open(out.join("composite.png")).unwrap();
    assert_eq!(composite.color(), image::ColorType::Rgba8);
    assert_eq!((composite.width(), composite.height()), (512, 512));
    let normals = image::open(out.join("normals.png")).unwrap();
    assert_eq!(normals.color(), image::ColorType::Rgb16);
    for l in layers {
        let colour = image::open(out.join(l["colour"].as_str().unwrap())).unwrap();
        assert_eq!(colour.color(), image::ColorType::Rgba8);
        let depth = image::open(out.join(l["depth"].as_str().unwrap())).unwrap();
        assert_eq!(depth.color(), image::ColorType::L16);
        let depth = depth.into_luma16();
        let covered = depth.pixels().filter(|p| p.0[0] != 0).count();
        assert_eq!(covered as u64, l["coverage"].as_u64().unwrap(), "0 means no sample");
        // Layer colour images have alpha exactly where the layer has samples.
        let colour = colour.into_rgba8();
        let with_alpha = colour.pixels().filter(|p| p.0[3] != 0).count();
        assert_eq!(with_alpha, covered);
    }
    // Next-distance images: a value exactly where a next sample exists.
    let n0 = image::open(out.join(layers[0]["next"].as_str().unwrap()))
        .unwrap()
        .into_luma16();
    assert!(n0.pixels().any(|p| p.0[0] != 0));

    // Depth increases from layer to layer at every pixel covered by both.
    let d0 = image::open(out.join("layers/depth-00.png")).unwrap().into_luma16();
    let d1 = image::open(out.join("layers/depth-01.png")).unwrap().into_luma16();
    for (a, b) in d0.pixels().zip(d1.pixels()) {
        if b.0[0] != 0 {
            assert!(a.0[0] != 0 && a.0[0] < b.0[0]);
        }
    }

    // Rendering a shallower scene into the same directory leaves no stale layer files.
    let flat = write(
        tmp.path(),
        "flat.json",
        r#"{"model": "tests/fixtures/triangle.obj", "size": [32, 32]}"#,
    );
    assert!(
        diaphane(&["render", flat.to_str().unwrap(), "--out", out.to_str().unwrap()])
            .status
            .success()
    );
    let mut files: Vec<String> = std::fs::read_dir(out.join("layers"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(files, ["depth-00.png", "layer-00.png", "next-00.png"]);
    let out_pngs = [("composite.png", 32), ("normals.png", 32)];
    for (f, side) in out_pngs {
        assert_eq!(image::open(out.join(f)).unwrap().width(), side);
    }
}

#[test]
fn the_reference_renderer_writes_the_same_kind_of_stack() {
    let tmp = tempfile::tempdir().unwrap();
    let spec = write(
        tmp.path(),
        "s.json",
        r#"{"model": "tests/fixtures/nested-boxes.obj", "size": [64, 48], "camera": {"yaw_deg": 30, "pitch_deg": 20}}"#,
    );
    let gpu = tmp.path().join("gpu");
    let cpu = tmp.path().join("cpu");
    assert!(
        diaphane(&["render", spec.to_str().unwrap(), "--out", gpu.to_str().unwrap()])
            .status
            .success()
    );
    let o = diaphane(&[
        "render",
        spec.to_str().unwrap(),
        "--out",
        cpu.to_str().unwrap(),
        "--reference",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(cpu.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["renderer"]["strategy"], "cpu-reference");
    assert_eq!(m["layers"].as_array().unwrap().len(), 4);
    let a = image::open(gpu.join("composite.png")).unwrap().into_rgba8();
    let b = image::open(cpu.join("composite.png")).unwrap().into_rgba8();
    let worst = a
        .pixels()
        .zip(b.pixels())
        .map(|(p, q)| (0..4).map(|k| p.0[k].abs_diff(q.0[k])).max().unwrap())
        .max()
        .unwrap();
    assert!(worst <= 2, "composites differ by {worst}/255");
}

#[test]
fn bad_input_is_a_clear_error_and_a_failing_exit_code() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let nan_obj = write(tmp.path(), "nan.obj", "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
    // The model root is the temp dir for the NaN model.
    let cases: Vec<(String, Vec<&str>, &str)> = vec![
        (
            r#"{"model": "models/bunny.obj", "camera": {"zoom": -2}}"#.into(),
            vec![],
            "camera.zoom",
        ),
        (
            r#"{"model": "models/bunny.obj", "camra": {}}"#.into(),
            vec![],
            "`camra`",
        ),
        (r#"{"model": "../etc/passwd"}"#.into(), vec![], "without `..`"),
        (r#"{"model": "models/missing.obj"}"#.into(), vec![], "missing.obj"),
        (
            r#"{"model": "models/bunny.obj", "meshes": {"ears": {"opacity": 1}}}"#.into(),
            vec![],
            "has no mesh named \"ears\"",
        ),
        (
            r#"{"model": "nan.obj"}"#.into(),
            vec!["--model-root", tmp.path().to_str().unwrap()],
            "nan.obj:3",
        ),
        ("{not json".into(), vec![], "line 1"),
    ];
    let _ = nan_obj;
    for (i, (json, extra, needle)) in cases.iter().enumerate() {
        let spec = write(tmp.path(), &format!("bad{i}.json"), json);
        let mut args = vec!["render", spec.to_str().unwrap(), "--out", out.to_str().unwrap()];
        args.extend(extra.iter().copied());
        let o = diaphane(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{json}: {err}");
        assert!(err.contains(needle), "{json}: expected {needle:?} in {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let o = diaphane(&["render", "no-such-scene.json", "--out", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no-such-scene.json"));
}

#[test]
fn the_gallery_renders_every_scene_and_reports_the_broken_ones() {
    let tmp = tempfile::tempdir().unwrap();
    let scenes = tmp.path().join("scenes");
    std::fs::create_dir(&scenes).unwrap();
    write(
        &scenes,
        "a-good.json",
        r#"{"model": "models/suzanne.obj", "size": [64, 64], "camera": {"yaw_deg": 20}}"#,
    );
    write(
        &scenes,
        "b-bad.json",
        r#"{"model": "models/suzanne.obj", "size": [0, 64]}"#,
    );
    let out = tmp.path().join("gallery");
    let o = diaphane(&[
        "gallery",
        "--no-effects",
        "--scenes",
        scenes.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "one scene is broken");
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    assert!(html.contains("examples/000/composite.png") && html.contains("a-good"));
    assert!(
        html.contains("b-bad") && html.contains("size"),
        "the error is on the page"
    );
    assert!(out.join("examples/000/manifest.json").exists());
}

#[test]
fn the_shipped_example_scenes_all_render() {
    // As `make run` does: generate the models that are not committed, then render.
    let o = diaphane(&["models", "build"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("gallery");
    let o = diaphane(&[
        "gallery",
        "--no-effects",
        "--scenes",
        "examples/scenes",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn the_effects_gallery_has_every_method_cue_and_figure() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("gallery");
    let o = diaphane(&[
        "gallery",
        "--models",
        "bunny,adk",
        "--size",
        "48",
        "--scenes",
        "none",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(out.join("index.html")).unwrap();
    for needle in [
        "labels-over",
        "ghosting",
        "opaque",
        "classic",
        "curvature",
        "fog(dP=5)",
        "bruckner",
        "three_point",
        "Gooch",
        "NPR",
        "chromadepth",
        "attention",
        "selective",
        "Fig. 4.1",
        "Fig. 4.2",
        "Fig. 4.3",
        "Fig. 4.4",
        "Fig. 4.5",
        "Fig. 4.6",
        "Fig. 4.7",
        "Fig. 4.8",
        "adk",
        "bunny",
    ] {
        assert!(html.contains(needle), "{needle} missing from the gallery");
    }
    // Under each card, what the presets resolved to: the ghosting preset's expression with
    // every parameter, the opaque preset's budget (one layer and one per label).
    for resolved in [
        "opacity probsum(curvature(sP=0.25, depth_gain=10), fog(dP=5))",
        "opacity 1 · shading",
        "budget 3 layers · 2 labels",
        "opacity bruckner(dP=3, sP=2.5)",
    ] {
        assert!(html.contains(resolved), "{resolved:?} missing from the gallery");
    }
    // Fig. 4.6: a reference and three Bruckner cards in each of its two rows.
    let fig46 = html
        .split("id=\"fig46\"")
        .nth(1)
        .unwrap()
        .split("<section")
        .next()
        .unwrap();
    assert_eq!(fig46.matches("<figure").count(), 8);
    assert!(!html.contains("failed"));
    // Every method and every cue shows the model: no blank white cell (with the earlier
    // default importance 0, `importance` and `bruckner` were; so was `labels-over`).
    let mut cells = 0;
    for section in ["methods", "cues"] {
        for dir in std::fs::read_dir(out.join(section)).unwrap() {
            let png = dir.unwrap().path().join("composite.png");
            let img = image::open(&png).unwrap().to_rgba8();
            let shown = img.pixels().filter(|p| p.0[..3].iter().any(|&c| c < 255 - 8)).count();
            let share = shown as f64 / (img.width() * img.height()) as f64;
            assert!(
                share > 0.1,
                "{}: only {:.1} % of the image shows anything",
                png.display(),
                share * 100.0
            );
            cells += 1;
        }
    }
    assert_eq!(cells, 2 * (4 + 8), "two models × (four methods + eight cues)");
}

#[test]
fn committed_molecular_models_regenerate_byte_for_byte() {
    let o = diaphane(&["models", "build", "--check"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("adk.obj: identical"), "{stdout}");
}

/// `diaphane analyze` with `args` and `--format json`, which must succeed: its report.
fn analyze_json(args: &[&str]) -> serde_json::Value {
    let o = diaphane(&[&["analyze"], args, &["--format", "json"]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Every file under `dir`, relative, sorted.
fn files_under(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

const SMALL: &[&str] = &[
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

#[test]
fn generate_writes_a_package_and_never_overwrites_one_unasked() {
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
fn generated_images_are_identical_on_a_rerun_and_cover_every_method() {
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
fn a_package_imports_exports_and_refuses_a_changed_model() {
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
fn bad_recipes_say_what_is_wrong() {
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
fn the_committed_demo_packages_are_what_their_recipes_generate() {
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
fn latin_square_prints_the_williams_rows() {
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
fn a_study_is_shown_configured_and_prerendered() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let pkg = tmp.path().join("pkg");
    let mut args = SMALL.to_vec();
    args.extend(["--slug", "small", "--out", pkg.to_str().unwrap()]);
    assert!(diaphane(&args).status.success());
    assert!(
        diaphane(&["study", "import", pkg.to_str().unwrap(), "--database", &db])
            .status
            .success()
    );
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
    let o = diaphane(&[
        "study",
        "prerender",
        "small",
        "--reference",
        "--cache",
        cache.to_str().unwrap(),
        "--database",
        &db,
    ]);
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
    let again = String::from_utf8_lossy(
        &diaphane(&[
            "study",
            "prerender",
            "small",
            "--reference",
            "--cache",
            cache.to_str().unwrap(),
            "--database",
            &db,
        ])
        .stdout,
    )
    .into_owned();
    assert_eq!(again.matches("(cached)").count(), 24, "{again}");
}

#[test]
fn serve_answers_health_checks_and_stops_cleanly_on_sigterm() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_diaphane"))
        .args([
            "serve",
            "--reference",
            "--addr",
            &format!("127.0.0.1:{port}"),
            "--database",
            &db,
        ])
        .args(["--cache", tmp.path().join("cache").to_str().unwrap()])
        .current_dir(repo())
        .env("RUST_LOG", "error")
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(30);
    let response = loop {
        if let Ok(mut s) = std::net::TcpStream::connect(("127.0.0.1", port)) {
            use std::io::{Read, Write};
            s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\nConnection: close\r\n\r\n")
                .unwrap();
            let mut r = String::new();
            s.read_to_string(&mut r).unwrap();
            break r;
        }
        assert!(std::time::Instant::now() < deadline, "the server did not start");
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    assert!(
        response.starts_with("HTTP/1.1 200") && response.ends_with("ok"),
        "{response}"
    );
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(10);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(std::time::Instant::now() < deadline, "SIGTERM did not stop the server");
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(status.success(), "a graceful stop exits 0, got {status}");
}

#[test]
fn export_writes_csv_files_whole_or_not_at_all() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let pkg = tmp.path().join("pkg");
    let mut args = SMALL.to_vec();
    args.extend(["--slug", "small", "--out", pkg.to_str().unwrap()]);
    assert!(diaphane(&args).status.success());
    assert!(
        diaphane(&["study", "import", pkg.to_str().unwrap(), "--database", &db])
            .status
            .success()
    );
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

fn diaphane_with_stdin(args: &[&str], stdin: &str) -> Output {
    use std::io::Write;
    let mut child = Command::new(env!("CARGO_BIN_EXE_diaphane"))
        .args(args)
        .current_dir(repo())
        .env("RUST_LOG", "error")
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("the binary runs");
    child.stdin.take().unwrap().write_all(stdin.as_bytes()).unwrap();
    child.wait_with_output().unwrap()
}

#[test]
fn admin_accounts_come_from_standard_input() {
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/db.sqlite", tmp.path().display());
    let create = |email: &str, password: &str, extra: &[&str]| {
        let mut args = vec![
            "admin",
            "create",
            "--email",
            email,
            "--password-stdin",
            "--database",
            &db,
        ];
        args.extend_from_slice(extra);
        diaphane_with_stdin(&args, password)
    };
    let o = create("Ada@Example.org", "a long enough passphrase\n", &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("created administrator ada@example.org"));
    let o = create("ada@example.org", "another long passphrase\n", &[]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("exists already"), "{}", stderr(&o));
    let o = create("bob@example.org", "short\n", &["--experimenter"]);
    assert!(!o.status.success());
    assert!(stderr(&o).contains("at least 12 characters"), "{}", stderr(&o));
    let o = create("not an address", "a long enough passphrase\n", &[]);
    assert!(
        !o.status.success() && stderr(&o).contains("not an e-mail address"),
        "{}",
        stderr(&o)
    );
    let o = create("bob@example.org", "", &["--experimenter"]);
    assert!(
        !o.status.success() && stderr(&o).contains("no password"),
        "{}",
        stderr(&o)
    );
    let o = create("bob@example.org", "bob's long passphrase\r\n", &["--experimenter"]);
    assert!(o.status.success(), "{}", stderr(&o));
    // The password never goes on the command line.
    let o = diaphane(&["admin", "create", "--email", "c@example.org", "--database", &db]);
    assert!(
        !o.status.success() && stderr(&o).contains("--password-stdin"),
        "{}",
        stderr(&o)
    );
    let o = diaphane(&["admin", "list", "--database", &db]);
    let listed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert_eq!(
        listed,
        "ada@example.org\tadministrator\nbob@example.org\texperimenter\n"
    );
    let o = diaphane_with_stdin(
        &[
            "admin",
            "password",
            "--email",
            "bob@example.org",
            "--password-stdin",
            "--database",
            &db,
        ],
        "bob's new long passphrase\n",
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let o = diaphane_with_stdin(
        &[
            "admin",
            "password",
            "--email",
            "zed@example.org",
            "--password-stdin",
            "--database",
            &db,
        ],
        "zed's new long passphrase\n",
    );
    assert!(
        !o.status.success() && stderr(&o).contains("no account"),
        "{}",
        stderr(&o)
    );
}

/// Two methods, a shape part with angle errors and times, a depth part with rates;
/// `ghosting` has one depth trial only, a practice row and an excluded row that must not count.
const TRIALS: &str = "participant,method,model,part,practice,excluded,time_ms,angle_error_deg,depth_error\r\n\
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
fn analyze_reads_a_trials_csv_into_the_documented_json() {
    let tmp = tempfile::tempdir().unwrap();
    let file = write(tmp.path(), "trials.csv", TRIALS);
    // Participant level, the default: one value per participant.
    let r = analyze_json(&[file.to_str().unwrap()]);
    assert_eq!(r["unit"], "participant");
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

/// docker-compose.yml cannot be run here (no Docker engine), so its shape is checked:
/// Postgres with a volume and a health check, the server waiting for it, the database
/// URL pointing at it, health checks on the server, and every `diaphane` command the
/// file runs accepted by the binary's argument parser.
#[test]
fn the_compose_file_describes_a_postgres_deployment() {
    let out = Command::new("/usr/bin/python3")
        .args([
            "-c",
            "import json, sys, yaml; print(json.dumps(yaml.safe_load(open(sys.argv[1]))))",
            repo().join("docker-compose.yml").to_str().unwrap(),
        ])
        .output()
        .expect("Debian's python3 with python3-yaml (make test installs it)");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let c: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let pg = &c["services"]["postgres"];
    assert!(pg["image"].as_str().unwrap().starts_with("postgres:"));
    assert!(pg["healthcheck"]["test"].to_string().contains("pg_isready"));
    let pg_volume = pg["volumes"][0].as_str().unwrap().split(':').next().unwrap();
    assert!(
        c["volumes"].get(pg_volume).is_some(),
        "the data volume {pg_volume} is declared"
    );
    let server = &c["services"]["server"];
    assert_eq!(server["depends_on"]["postgres"]["condition"], "service_healthy");
    let url = server["environment"]["DATABASE_URL"].as_str().unwrap();
    assert!(
        url.starts_with("postgres://diaphane:") && url.ends_with("@postgres:5432/diaphane"),
        "{url}"
    );
    assert!(server["healthcheck"]["test"].to_string().contains("/healthz"));
    assert_eq!(server["build"], ".");
    // Published on loopback only, behind the proxy, trusting its X-Forwarded-For and
    // marking cookies Secure; the demo only when asked.
    for name in ["server", "server-sqlite"] {
        for port in c["services"][name]["ports"].as_array().unwrap() {
            assert!(port.as_str().unwrap().starts_with("127.0.0.1:"), "{name}: {port}");
        }
        assert_eq!(
            c["services"][name]["environment"]["DIAPHANE_DEMO"],
            "${DIAPHANE_DEMO:-0}"
        );
    }
    let command = server["command"][0].as_str().unwrap();
    assert!(
        command.contains("--trust-forwarded-for") && command.contains("--secure-cookies"),
        "{command}"
    );
    let proxy = &c["services"]["proxy"];
    assert_eq!(proxy["depends_on"]["server"]["condition"], "service_healthy");
    assert!(
        proxy["command"].to_string().contains("server:8080"),
        "{}",
        proxy["command"]
    );
    let dockerfile = std::fs::read_to_string(repo().join("Dockerfile")).unwrap();
    assert!(dockerfile.contains("curl"), "the health check's curl is in the image");
    // The image's last USER is not root, and the servers run on a read-only root file
    // system with their data in volumes.
    let user = dockerfile
        .lines()
        .filter_map(|l| l.trim().strip_prefix("USER "))
        .next_back()
        .expect("the Dockerfile sets a USER");
    assert!(
        !["root", "0", "0:0"].contains(&user.trim()) && !user.starts_with("0:"),
        "USER {user}"
    );
    for name in ["server", "server-sqlite"] {
        let s = &c["services"][name];
        assert_eq!(s["read_only"], true, "{name}");
        assert!(s["volumes"].to_string().contains("/data"), "{name}");
    }
    // A forgotten password is an error, not a default everyone knows.
    let raw = std::fs::read_to_string(repo().join("docker-compose.yml")).unwrap();
    assert!(!raw.contains("POSTGRES_PASSWORD:-"), "POSTGRES_PASSWORD has no default");
    assert!(
        pg["environment"]["POSTGRES_PASSWORD"]
            .as_str()
            .unwrap()
            .starts_with("${POSTGRES_PASSWORD:?"),
        "{}",
        pg["environment"]["POSTGRES_PASSWORD"]
    );
    // The "scale" profile: two web servers that render nothing and one worker on one
    // Postgres and one stimulus store, behind a proxy that balances both.
    for name in ["web-1", "web-2"] {
        let command = c["services"][name]["command"][0].as_str().unwrap();
        assert!(
            command.contains("--render remote") && command.contains("--stimulus-store postgres"),
            "{command}"
        );
        assert_eq!(c["services"][name]["read_only"], true, "{name}");
    }
    let worker = c["services"]["render-worker"]["command"][0].as_str().unwrap();
    assert!(worker.contains("diaphane worker --stimulus-store postgres"), "{worker}");
    for name in ["web-1", "web-2", "render-worker"] {
        assert_eq!(
            c["services"][name]["environment"]["DATABASE_URL"],
            server["environment"]["DATABASE_URL"]
        );
        assert!(
            c["services"][name]["volumes"]
                .to_string()
                .contains("uploads:/app/models/uploads"),
            "{name}"
        );
    }
    let balanced = c["services"]["proxy-scale"]["command"].to_string();
    assert!(
        balanced.contains("web-1:8080") && balanced.contains("web-2:8080"),
        "{balanced}"
    );
    let gpu = std::fs::read_to_string(repo().join("docker-compose.gpu.yml")).unwrap();
    assert!(
        gpu.contains("render-worker:") && gpu.contains("capabilities: [gpu]"),
        "{gpu}"
    );
    for name in ["server", "server-sqlite", "web-1", "web-2", "render-worker"] {
        let command = c["services"][name]["command"][0].as_str().unwrap().to_string();
        for step in command.split("&&") {
            let words: Vec<&str> = step.split_whitespace().skip_while(|w| *w == "exec").skip(1).collect();
            // The same arguments with --help: clap checks every flag before printing help.
            let mut args = words.clone();
            args.push("--help");
            let o = diaphane(&args);
            assert!(
                o.status.success(),
                "{name}: `diaphane {}`: {}",
                words.join(" "),
                stderr(&o)
            );
        }
    }
}

#[test]
fn bench_accuracy_measures_every_budget_against_the_complete_render() {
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

/// The CSV of a study with attention checks and a hidden page: `analyze` leaves checks
/// and spoilt times out by itself, and `--exclusion-rules` leaves out exactly the
/// participants the rules name, with the counts.
const QUALITY_TRIALS: &str = "participant,method,model,part,practice,attention_check,attention_failed,time_ms,timing_invalid,hidden_ms,focus_losses,angle_error_deg\r\n\
1,classic,bunny,shape,0,0,,1000,0,0,0,10\r\n\
1,classic,bunny,shape,0,1,1,400,0,0,0,45\r\n\
2,classic,bunny,shape,0,0,,3000,0,0,0,30\r\n\
2,classic,bunny,shape,0,0,,90000,1,60000,1,20\r\n\
2,classic,bunny,shape,0,1,0,2000,0,0,0,3\r\n\
3,classic,bunny,shape,0,0,,2000,0,0,0,40\r\n";

#[test]
fn analyze_applies_the_exclusion_rules_and_reports_them() {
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

/// `serve --demo` (DIAPHANE_DEMO=1 in the compose file) imports and opens the demo once;
/// a demo an experimenter closed stays closed on the next start.
#[test]
fn serve_demo_opens_the_demo_once_and_never_reopens_it() {
    use std::io::{Read, Write};
    let tmp = tempfile::tempdir().unwrap();
    let db = format!("sqlite://{}/demo.db", tmp.path().display());
    let serve_once = || {
        let port = std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let mut child = Command::new(env!("CARGO_BIN_EXE_diaphane"))
            .args([
                "serve",
                "--demo",
                "--reference",
                "--addr",
                &format!("127.0.0.1:{port}"),
                "--database",
                &db,
            ])
            .arg("--cache")
            .arg(tmp.path().join("stimuli"))
            .current_dir(repo())
            .env("RUST_LOG", "error")
            .spawn()
            .unwrap();
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(120);
        loop {
            let up = std::net::TcpStream::connect(("127.0.0.1", port)).is_ok_and(|mut s| {
                let _ = s.write_all(b"GET /healthz HTTP/1.1\r\nHost: t\r\nConnection: close\r\n\r\n");
                let mut answer = String::new();
                let _ = s.read_to_string(&mut answer);
                answer.starts_with("HTTP/1.1 200")
            });
            if up {
                break;
            }
            assert!(std::time::Instant::now() < deadline, "the server did not come up");
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        child.kill().unwrap();
        child.wait().unwrap();
    };
    let status = || {
        let o = diaphane(&["study", "show", "demo", "--database", &db]);
        assert!(o.status.success(), "{}", stderr(&o));
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    serve_once();
    assert!(status().contains("demo (open)"), "{}", status());
    let o = diaphane(&["study", "close", "demo", "--database", &db]);
    assert!(o.status.success(), "{}", stderr(&o));
    serve_once();
    let shown = status();
    assert!(shown.contains("demo (closed)"), "{shown}");
}

#[test]
fn bench_studio_reports_frames_a_second_for_each_case() {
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

#[test]
fn render_says_what_it_set_aside_in_a_model_from_the_wild() {
    // A Blender-style export whose faces name texture coordinates it never defines and
    // whose material line is empty: the surface renders, and stderr says what was left.
    let tmp = tempfile::tempdir().unwrap();
    write(
        tmp.path(),
        "wild.obj",
        "o Cube\nv -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nusemtl\nf 1/1 2/2 3/3\nf 1/1 3/3 4/4\n",
    );
    let spec = write(tmp.path(), "wild.json", r#"{"model": "wild.obj", "size": [32, 32]}"#);
    let out = tmp.path().join("out");
    let o = diaphane(&[
        "render",
        spec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--model-root",
        tmp.path().to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    assert!(out.join("composite.png").exists());
    assert!(
        stderr.contains(
            "wild.obj: ignored 6 texture references to texture coordinates the file does not define, first at line 7"
        ),
        "{stderr}"
    );
    assert!(
        stderr.contains("ignored 1 `usemtl` lines without a material name"),
        "{stderr}"
    );
}

/// `stimuli gc` reports what no study refers to and deletes only with --delete; the
/// `postgres` store on SQLite is refused with the reason.
#[test]
fn stimuli_gc_reports_before_it_deletes() {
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
