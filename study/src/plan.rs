//! A participant's sequence of trials, from the study package and their cell: the
//! thesis's flow (appendix A) — shape practice and trials, depth practice and trials,
//! text practice and trials — with the models of each part in the order of the
//! participant's Latin-square row and every stimulus in the participant's method.

use crate::design::{DesignError, williams};
pub use crate::part::Part;
use diaphane_generator::{PackageScene, Side, StudyPackage, Task};
use diaphane_renderer::{ModelRoot, Scene, SceneSpec};

/// Why a participant's plan cannot be made from a package: each a package the generator
/// would not have written, or a cell the study does not have.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("method {0} is not in the study")]
    NoMethod(usize),
    #[error("row {0} is not in the study's Latin square")]
    NoRow(usize),
    #[error("depth scene {0} has no left and right label, or no answer")]
    NoDepthAnswer(String),
    #[error("text trial {0} names no scene")]
    NoTextScene(String),
    #[error(transparent)]
    Design(#[from] DesignError),
    /// A spec that does not serialise (never, for a spec that parsed).
    #[error("a stimulus's spec: {0}")]
    Spec(String),
    /// A stimulus that does not resolve (its model is missing or not the package's).
    #[error("scene {scene}: {source}")]
    Scene {
        scene: String,
        #[source]
        source: diaphane_renderer::RenderError,
    },
}

/// What a trial asks and the answer it is scored against (the answer never leaves the
/// server).
#[derive(Clone, Debug, PartialEq)]
pub enum Answer {
    Normal([f64; 3]),
    Closer(Side),
    Text(String),
}

#[derive(Clone, Debug, PartialEq)]
pub struct PlannedTrial {
    /// Unique within the participant's sequence: `shape:<scene>:<gauge>`,
    /// `depth:<scene>`, `text:<text trial>`.
    pub key: String,
    pub part: Part,
    pub practice: bool,
    pub scene_id: String,
    pub model: String,
    /// The gauge's pixel (shape trials).
    pub gauge: Option<[u32; 2]>,
    /// Depth trials: the texts of the left and the right label, which the answer
    /// buttons name (the labels are on the stimulus anyway; which is closer is not sent).
    pub labels: Option<[String; 2]>,
    /// Text trials on a depth scene (`text_task: "thesis"`): which of its two labels
    /// the participant retypes.
    pub text_side: Option<diaphane_generator::Side>,
    pub size: [u32; 2],
    /// The stimulus: the scene in the participant's method.
    pub spec: SceneSpec,
    pub answer: Answer,
    /// An attention check (reported apart, left out of the analysis), with the
    /// instruction the page writes on its stimulus.
    pub attention_check: bool,
    pub instruction: Option<String>,
}

/// The test models of a package (those in non-practice scenes), in package order: the
/// conditions the Latin square counterbalances.
pub fn test_models(package: &StudyPackage) -> Vec<String> {
    package
        .models
        .iter()
        .filter(|m| {
            package
                .scenes
                .iter()
                .any(|s| !s.practice && !s.attention_check && s.model_name == m.name)
        })
        .map(|m| m.name.clone())
        .collect()
}

/// The Latin square over a package's test models: the rows participants are assigned to.
pub fn latin_rows(package: &StudyPackage) -> Result<Vec<Vec<usize>>, DesignError> {
    williams(test_models(package).len().max(1))
}

/// The trials of the participant in Latin-square `row` with method `method` (0-based).
pub fn plan(package: &StudyPackage, row: usize, method: usize) -> Result<Vec<PlannedTrial>, PlanError> {
    let m = package.methods.get(method).ok_or(PlanError::NoMethod(method))?;
    let models = test_models(package);
    let rows = latin_rows(package)?;
    let order: Vec<&str> = rows
        .get(row)
        .ok_or(PlanError::NoRow(row))?
        .iter()
        .filter_map(|&i| models.get(i).map(String::as_str))
        .collect();
    let with_method = |s: &PackageScene| m.applied(&s.spec);
    let practice = |task: Task| package.scenes.iter().filter(move |s| s.practice && s.task == task);
    let tests = |task: Task, model: &str| {
        let model = model.to_string();
        package
            .scenes
            .iter()
            .filter(move |s| !s.practice && !s.attention_check && s.task == task && s.model_name == model)
    };
    // A part's attention checks, by the number of its test trials each follows.
    let checks = |task: Task| {
        let mut c: Vec<&PackageScene> = package
            .scenes
            .iter()
            .filter(|s| s.attention_check && s.task == task)
            .collect();
        c.sort_by_key(|s| (s.after_trials, s.id.clone()));
        c
    };
    // Inserts each check after its number of the part's test trials (which start at
    // `start` in `out`): the checks' places do not depend on the row, and the test
    // trials keep the row's order.
    let insert_checks = |out: &mut Vec<PlannedTrial>, start: usize, checks: Vec<PlannedTrial>, after: Vec<usize>| {
        for (t, a) in checks.into_iter().zip(after).rev() {
            let at = (start + a).min(out.len());
            out.insert(at, t);
        }
    };
    let mut out = Vec::new();
    let shape_trials = |s: &PackageScene, out: &mut Vec<PlannedTrial>| {
        for (i, g) in s.truth.gauges.iter().enumerate() {
            out.push(PlannedTrial {
                key: format!("shape:{}:{i}", s.id),
                part: Part::Shape,
                practice: s.practice,
                scene_id: s.id.clone(),
                model: s.model_name.clone(),
                gauge: Some([g.x, g.y]),
                labels: None,
                text_side: None,
                size: s.spec.size,
                spec: with_method(s),
                answer: Answer::Normal(g.normal),
                attention_check: s.attention_check,
                instruction: s.instruction.clone(),
            });
        }
    };
    let depth_trial = |s: &PackageScene| -> Result<PlannedTrial, PlanError> {
        Ok(PlannedTrial {
            key: format!("depth:{}", s.id),
            part: Part::Depth,
            practice: s.practice,
            scene_id: s.id.clone(),
            model: s.model_name.clone(),
            gauge: None,
            labels: match (&s.left_text, &s.right_text) {
                (Some(l), Some(r)) => Some([l.clone(), r.clone()]),
                _ => return Err(PlanError::NoDepthAnswer(s.id.clone())),
            },
            text_side: None,
            size: s.spec.size,
            spec: with_method(s),
            answer: Answer::Closer(s.closer.ok_or_else(|| PlanError::NoDepthAnswer(s.id.clone()))?),
            attention_check: s.attention_check,
            instruction: s.instruction.clone(),
        })
    };
    for s in practice(Task::Shape) {
        shape_trials(s, &mut out);
    }
    let start = out.len();
    for model in &order {
        for s in tests(Task::Shape, model) {
            shape_trials(s, &mut out);
        }
    }
    let mut shape_checks = Vec::new();
    let mut shape_after = Vec::new();
    for s in checks(Task::Shape) {
        shape_trials(s, &mut shape_checks);
        shape_after.push(s.after_trials.unwrap_or(1) as usize);
    }
    insert_checks(&mut out, start, shape_checks, shape_after);
    for s in practice(Task::Depth) {
        out.push(depth_trial(s)?);
    }
    let start = out.len();
    for model in &order {
        for s in tests(Task::Depth, model) {
            out.push(depth_trial(s)?);
        }
    }
    let mut depth_checks = Vec::new();
    let mut depth_after = Vec::new();
    for s in checks(Task::Depth) {
        depth_checks.push(depth_trial(s)?);
        depth_after.push(s.after_trials.unwrap_or(1) as usize);
    }
    insert_checks(&mut out, start, depth_checks, depth_after);
    let text_trials = package
        .text_trials
        .iter()
        .filter(|t| t.practice)
        .chain(order.iter().flat_map(|model| {
            package.text_trials.iter().filter(move |t| {
                !t.practice && package.scenes.iter().any(|s| s.id == t.scene && s.model_name == *model)
            })
        }));
    for t in text_trials {
        let s = package
            .scenes
            .iter()
            .find(|s| s.id == t.scene)
            .ok_or_else(|| PlanError::NoTextScene(t.id.clone()))?;
        out.push(PlannedTrial {
            key: format!("text:{}", t.id),
            part: Part::Text,
            practice: t.practice,
            scene_id: s.id.clone(),
            model: s.model_name.clone(),
            gauge: None,
            labels: None,
            text_side: t.side,
            size: s.spec.size,
            spec: with_method(s),
            answer: Answer::Text(t.text.clone()),
            attention_check: false,
            instruction: None,
        });
    }
    Ok(out)
}

/// A planned trial and the content hash of its stimulus (what `/stimuli/{hash}.png`
/// names and the render cache keys).
#[derive(Clone, Debug)]
pub struct Planned {
    pub trial: PlannedTrial,
    pub hash: String,
}

/// The plan of one cell with every stimulus resolved for its content hash: what the
/// study server serves a participant of that cell, and what `study prerender` renders.
pub fn stimuli(
    package: &StudyPackage,
    row: usize,
    method: usize,
    models: &ModelRoot,
) -> Result<Vec<Planned>, PlanError> {
    plan(package, row, method)?
        .into_iter()
        .map(|t| {
            let scene = Scene::resolve(t.spec.clone(), models).map_err(|source| PlanError::Scene {
                scene: t.scene_id.clone(),
                source,
            })?;
            Ok(Planned {
                hash: scene.content_hash,
                trial: t,
            })
        })
        .collect()
}

/// [`stimuli`], with the content hash of each spec already resolved looked up in
/// `known` (spec JSON → hash) and each new one added: the cells of one method hold the
/// same stimuli in another order, so a server planning every cell resolves each scene
/// once. (A hash follows from the spec and the model files alone.)
pub fn stimuli_known(
    package: &StudyPackage,
    row: usize,
    method: usize,
    models: &ModelRoot,
    known: &std::sync::Mutex<diaphane_cache::Lru<String, String>>,
) -> Result<Vec<Planned>, PlanError> {
    plan(package, row, method)?
        .into_iter()
        .map(|t| {
            let key = serde_json::to_string(&t.spec).map_err(|e| PlanError::Spec(e.to_string()))?;
            let cached = known.lock().map_or(None, |mut k| k.get(&key).cloned());
            let hash = match cached {
                Some(h) => h,
                None => {
                    let scene = Scene::resolve(t.spec.clone(), models).map_err(|source| PlanError::Scene {
                        scene: t.scene_id.clone(),
                        source,
                    })?;
                    if let Ok(mut k) = known.lock() {
                        k.insert(key, scene.content_hash.clone());
                    }
                    scene.content_hash
                }
            };
            Ok(Planned { hash, trial: t })
        })
        .collect()
}

/// Every distinct stimulus of every cell of the study, (hash, spec) in plan order.
pub fn every_stimulus(package: &StudyPackage, models: &ModelRoot) -> Result<Vec<(String, SceneSpec)>, PlanError> {
    let mut seen = std::collections::BTreeSet::new();
    let mut out = Vec::new();
    for row in 0..latin_rows(package)?.len() {
        for method in 0..package.methods.len() {
            for p in stimuli(package, row, method, models)? {
                if seen.insert(p.hash.clone()) {
                    out.push((p.hash, p.trial.spec));
                }
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn demo() -> StudyPackage {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../studies/demo/study.json")).unwrap();
        StudyPackage::from_json(&text).unwrap()
    }

    #[test]
    fn the_demo_plan_follows_the_thesis_flow_and_the_row_order() {
        let p = demo();
        let models = test_models(&p);
        assert_eq!(models, ["gramicidin", "adr1", "adk", "hiv-protease"]);
        // Row 1 of fig. 5.3 is 1 2 4 3: gramicidin, adr1, hiv-protease, adk.
        let trials = plan(&p, 0, 2).unwrap();
        let parts: Vec<(Part, bool)> = trials.iter().map(|t| (t.part, t.practice)).collect();
        // Practice first in each part, parts in order shape, depth, text.
        let mut seen = Vec::new();
        for w in &parts {
            if seen.last() != Some(w) {
                seen.push(*w);
            }
        }
        assert_eq!(
            seen,
            vec![
                (Part::Shape, true),
                (Part::Shape, false),
                (Part::Depth, true),
                (Part::Depth, false),
                (Part::Text, true),
                (Part::Text, false)
            ]
        );
        let shape_models: Vec<&str> = trials
            .iter()
            .filter(|t| t.part == Part::Shape && !t.practice && !t.attention_check)
            .map(|t| t.model.as_str())
            .collect();
        let mut order = shape_models.clone();
        order.dedup();
        assert_eq!(order, ["gramicidin", "adr1", "hiv-protease", "adk"]);
        assert_eq!(shape_models.len(), 16, "4 gauges × 4 models (thesis: 16 shape values)");
        assert_eq!(
            trials
                .iter()
                .filter(|t| t.part == Part::Depth && !t.practice && !t.attention_check)
                .count(),
            16
        );
        assert_eq!(trials.iter().filter(|t| t.part == Part::Text && !t.practice).count(), 4);
        // Depth trials name their two labels, left first, and nothing else does.
        for t in &trials {
            let scene = p.scenes.iter().find(|s| s.id == t.scene_id).unwrap();
            match t.part {
                Part::Depth => assert_eq!(
                    t.labels.clone().map(|[l, r]| (l, r)),
                    Some((scene.left_text.clone().unwrap(), scene.right_text.clone().unwrap()))
                ),
                _ => assert!(t.labels.is_none()),
            }
        }
        // Every stimulus is in the participant's method, keys are unique.
        assert!(
            trials
                .iter()
                .all(|t| t.spec.method == Some(diaphane_renderer::spec::Method::Ghosting))
        );
        let mut keys: Vec<&str> = trials.iter().map(|t| t.key.as_str()).collect();
        keys.sort();
        keys.dedup();
        assert_eq!(keys.len(), trials.len());
        assert!(plan(&p, 4, 0).is_err());
        assert!(plan(&p, 0, 4).is_err());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(48))]
        /// Wherever a package places its attention checks, they never open their part,
        /// sit after exactly the test trials they name, and leave the Latin square and
        /// every cell's sequence of test trials as they are without them.
        #[test]
        fn checks_never_come_first_nor_change_the_latin_square(
            shape_after in 1usize..=16, depth_after in 1usize..=16, row in 0usize..4, method in 0usize..4
        ) {
            let mut p = demo();
            for s in p.scenes.iter_mut().filter(|s| s.attention_check) {
                s.after_trials = Some(if s.task == diaphane_generator::Task::Shape { shape_after } else { depth_after } as u32);
            }
            p.check().unwrap();
            let mut without = p.clone();
            without.scenes.retain(|s| !s.attention_check);
            proptest::prop_assert_eq!(latin_rows(&p).unwrap(), latin_rows(&without).unwrap());
            proptest::prop_assert_eq!(test_models(&p), test_models(&without));
            let with_checks = plan(&p, row, method).unwrap();
            let plain: Vec<String> = plan(&without, row, method).unwrap().into_iter().map(|t| t.key).collect();
            let kept: Vec<String> = with_checks.iter().filter(|t| !t.attention_check).map(|t| t.key.clone()).collect();
            proptest::prop_assert_eq!(kept, plain);
            for part in [Part::Shape, Part::Depth] {
                let tests: Vec<&PlannedTrial> = with_checks.iter().filter(|t| t.part == part && !t.practice).collect();
                let at = tests.iter().position(|t| t.attention_check).expect("one check per part");
                proptest::prop_assert!(at >= 1, "a check opens the {:?} part", part);
                let after = if part == Part::Shape { shape_after } else { depth_after };
                proptest::prop_assert_eq!(at, after, "the check follows the test trials it names");
                proptest::prop_assert!(tests[at].instruction.is_some());
            }
        }
    }
}
