//! Robustness of the renderer's parsers under mutated and random input (proptest-driven
//! fuzzing): the OBJ loader and the scene spec. Each input is parsed; the answer may be
//! a model / a spec or an error, never a panic, never a hang, and an error always says
//! something. CI runs 256 cases per target (seconds); for a longer run:
//! `PROPTEST_CASES=100000 cargo test --release -p diaphane-renderer --test fuzz`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use diaphane_fuzz::{mutate, within};
use diaphane_renderer::SceneSpec;
use diaphane_renderer::geometry::load_obj_bytes;
use proptest::prelude::*;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn files(dir: &str, ext: &str) -> Vec<Vec<u8>> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(repo().join(dir))
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|e| e == ext))
        .collect();
    v.sort();
    v.iter().map(|p| std::fs::read(p).unwrap()).collect()
}

/// A case must finish within this (generous, for debug builds on two cores): a parser
/// that stalls on some input fails the case (`within` watches from another thread).
const PER_CASE: Duration = Duration::from_secs(5);

proptest! {
    #[test]
    fn the_obj_loader_never_panics(
        seed in any::<prop::sample::Index>(),
        choices in prop::collection::vec((any::<u64>(), any::<u64>()), 0..12),
        random in prop::collection::vec(any::<u8>(), 0..512),
        use_random in any::<bool>(),
    ) {
        let seeds = files("tests/fixtures", "obj");
        let input = if use_random { random } else { mutate(&seeds[seed.index(seeds.len())], &choices) };
        let loaded = within(PER_CASE, move || load_obj_bytes(&input, Path::new("fuzz.obj")));
        prop_assert!(loaded.is_some(), "the loader hung");
        match loaded.unwrap() {
            Ok(model) => {
                // What loads is usable: finite bounds, unit normals.
                if let Some(b) = model.bounds() {
                    prop_assert!(b.min.iter().chain(b.max.iter()).all(|x| x.is_finite()));
                }
                for m in &model.meshes {
                    for n in &m.normals {
                        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                        prop_assert!((l - 1.0).abs() < 1e-3 || l == 0.0, "normal {n:?}");
                    }
                }
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn scene_specs_never_panic(
        seed in any::<prop::sample::Index>(),
        choices in prop::collection::vec((any::<u64>(), any::<u64>()), 0..12),
    ) {
        let seeds = files("examples/scenes", "json");
        let input = mutate(&seeds[seed.index(seeds.len())], &choices);
        // The API takes text: invalid UTF-8 is the caller's to refuse (lossily replaced).
        let text = String::from_utf8_lossy(&input).into_owned();
        let parsed = within(PER_CASE, move || SceneSpec::from_json(&text));
        prop_assert!(parsed.is_some(), "the parser hung");
        match parsed.unwrap() {
            // What parses is valid and survives a round trip.
            Ok(spec) => {
                let again = SceneSpec::from_json(&serde_json::to_string(&spec).unwrap());
                prop_assert!(again.is_ok(), "{:?}", again.err());
            }
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
