//! The presets' stimuli keep their hashes across changes to how methods are written: a
//! study imported earlier renders, and finds its cached stimuli (`<hash>.png`), exactly
//! as before. `studies/demo/stimulus-hashes.json` holds the demo's hashes as the release
//! that introduced methods of one's own computed them, checked then against the previous
//! release's `diaphane render` manifests (docs/generator.md). Regenerate it only for a
//! change that is meant to change every stimulus, with `DIAPHANE_BLESS=1`.

use std::collections::BTreeMap;
use std::path::PathBuf;

use diaphane_generator::StudyPackage;
use diaphane_renderer::modelgen::Catalogue;
use diaphane_renderer::{ModelRoot, Scene};

#[test]
fn the_demo_presets_keep_their_stimulus_hashes() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    Catalogue::load(&root.join("models/catalogue.json"))
        .unwrap()
        .ensure_generated(&root.join("models"))
        .unwrap();
    let models = ModelRoot::new(root.clone());
    let text = std::fs::read_to_string(root.join("studies/demo/study.json")).unwrap();
    let package = StudyPackage::from_json(&text).unwrap();
    let mut hashes = BTreeMap::new();
    for s in &package.scenes {
        for m in &package.methods {
            assert!(m.preset().is_some(), "the demo compares the presets");
            let scene = Scene::resolve(m.applied(&s.spec), &models).unwrap();
            hashes.insert(format!("{}/{}", s.id, m.name()), scene.content_hash);
        }
    }
    assert_eq!(hashes.len(), package.scenes.len() * 4);
    let path = root.join("studies/demo/stimulus-hashes.json");
    if std::env::var_os("DIAPHANE_BLESS").is_some() {
        std::fs::write(&path, serde_json::to_string_pretty(&hashes).unwrap() + "\n").unwrap();
    }
    let expected: BTreeMap<String, String> = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(
        hashes, expected,
        "a preset's stimulus hash changed: cached stimuli would be re-rendered"
    );
}
