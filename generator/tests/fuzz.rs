//! Robustness of study packages and recipes under mutated input (proptest-driven
//! fuzzing): `StudyPackage::from_json` (which also checks every answer's form) and
//! `Recipe::from_json`, seeded with the committed demo package and recipe. An error,
//! never a panic or a hang. CI runs 256 cases each; longer:
//! `PROPTEST_CASES=100000 cargo test --release -p diaphane-generator --test fuzz`.

use std::path::PathBuf;
use std::time::Duration;

use diaphane_fuzz::{mutate, within};
use diaphane_generator::{Recipe, StudyPackage};
use proptest::prelude::*;

fn demo(file: &str) -> Vec<u8> {
    std::fs::read(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../studies/demo")
            .join(file),
    )
    .unwrap()
}

proptest! {
    #[test]
    fn packages_never_panic(choices in prop::collection::vec((any::<u64>(), any::<u64>()), 1..8)) {
        let input = mutate(&demo("study.json"), &choices);
        let text = String::from_utf8_lossy(&input).into_owned();
        let parsed = within(Duration::from_secs(10), move || StudyPackage::from_json(&text));
        prop_assert!(parsed.is_some(), "the package parser hung");
        match parsed.unwrap() {
            // A mutation that still parses is a package that passes its own checks.
            Ok(p) => prop_assert!(p.check().is_ok()),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    #[test]
    fn recipes_never_panic(choices in prop::collection::vec((any::<u64>(), any::<u64>()), 0..12)) {
        let input = mutate(&demo("recipe.json"), &choices);
        let text = String::from_utf8_lossy(&input).into_owned();
        let parsed = within(Duration::from_secs(10), move || Recipe::from_json(&text));
        prop_assert!(parsed.is_some(), "the recipe parser hung");
        match parsed.unwrap() {
            Ok(r) => prop_assert!(r.validate().is_ok()),
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }
}
