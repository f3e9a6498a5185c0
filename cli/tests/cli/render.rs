//! `render`, `gallery` and `models`: the stack and manifest written, the gallery's
//! sections, the example scenes, the committed models regenerated.

use super::*;

/// On a machine with no desktop session (a server, CI), starting the renderer prints
/// nothing that reads as a failure: OpenGL's EGL used to probe for a Wayland display
/// and libwayland printed "error: XDG_RUNTIME_DIR is invalid or not set" on every
/// command that made an adapter.
#[test]
pub(crate) fn the_renderer_starts_without_a_desktop_session_and_prints_no_error() {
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
pub(crate) fn render_writes_the_whole_stack_and_a_manifest_that_describes_it() {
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
pub(crate) fn the_reference_renderer_writes_the_same_kind_of_stack() {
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
pub(crate) fn bad_input_is_a_clear_error_and_a_failing_exit_code() {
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
pub(crate) fn the_gallery_renders_every_scene_and_reports_the_broken_ones() {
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
pub(crate) fn the_shipped_example_scenes_all_render() {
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
pub(crate) fn the_effects_gallery_has_every_method_cue_and_figure() {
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
pub(crate) fn committed_molecular_models_regenerate_byte_for_byte() {
    let o = diaphane(&["models", "build", "--check"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{stdout}{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("adk.obj: identical"), "{stdout}");
}

#[test]
pub(crate) fn render_says_what_it_set_aside_in_a_model_from_the_wild() {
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
