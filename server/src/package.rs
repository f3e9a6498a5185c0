//! Writing and reading study packages on disk: `study.json` and, on request, the
//! pre-rendered 2.5D export of every scene in every method (the thesis's image sets).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use diaphane_generator::StudyPackage;
use diaphane_renderer::{ModelRoot, Scene};

use crate::render::{Engine, render_to_dir_with};

/// Writes `package` into `dir`. With `images`, every scene is rendered in every method
/// into `images/<scene>/<method>/` first and the scenes list those files. `study.json`
/// is written last, through a temporary file and a rename: a run that fails leaves no
/// package that looks complete. An existing package is replaced only with `force`.
pub fn write_package(
    dir: &Path,
    package: &mut StudyPackage,
    images: Option<&Engine<'_>>,
    models: &ModelRoot,
    force: bool,
) -> Result<PathBuf> {
    let study = dir.join("study.json");
    if study.exists() && !force {
        bail!("{} exists; pass --force to replace it", study.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    if let Some(engine) = images {
        for scene in &mut package.scenes {
            for method in &package.methods {
                let mut spec = scene.spec.clone();
                spec.method = Some(*method);
                let resolved = Scene::resolve(spec, models).with_context(|| format!("scene {}", scene.id))?;
                let rel = format!("images/{}/{}", scene.id, method.name());
                render_to_dir_with(&resolved, engine, &dir.join(&rel), false)
                    .with_context(|| format!("rendering scene {} with {}", scene.id, method.name()))?;
                scene
                    .methods
                    .insert(method.name().to_string(), format!("{rel}/composite.png"));
                if scene.normal_map.is_none() {
                    scene.normal_map = Some(format!("{rel}/normals.png"));
                }
            }
        }
    }
    let tmp = dir.join(format!(".study.json.tmp{}", std::process::id()));
    std::fs::write(&tmp, package.to_json_bytes()).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, &study).with_context(|| format!("renaming {} to {}", tmp.display(), study.display()))?;
    Ok(study)
}

/// Reads a package from its directory or its `study.json`.
pub fn read_package(path: &Path) -> Result<StudyPackage> {
    let file = if path.is_dir() {
        path.join("study.json")
    } else {
        path.to_path_buf()
    };
    let meta = std::fs::metadata(&file).with_context(|| format!("reading {}", file.display()))?;
    if meta.len() > diaphane_generator::package::MAX_PACKAGE_BYTES as u64 {
        bail!(
            "{} is {} bytes; a study package is at most {}",
            file.display(),
            meta.len(),
            diaphane_generator::package::MAX_PACKAGE_BYTES
        );
    }
    let text = std::fs::read_to_string(&file).with_context(|| format!("reading {}", file.display()))?;
    StudyPackage::from_json(&text).with_context(|| format!("in {}", file.display()))
}

/// Checks a package against the models on disk before it becomes a study: each model
/// must be the very file the package was made from (blake3), and every scene must pass
/// the generator's checks again against the geometry
/// ([`diaphane_generator::verify_package`]), since the ground truth is only true for it
/// and a hand-edited package could carry answers that are not. Every scene must also be
/// within what the server renders ([`crate::worker::check_limits`]).
pub fn verify_against_models(package: &StudyPackage, models: &ModelRoot) -> Result<()> {
    for s in &package.scenes {
        crate::worker::check_limits(&s.spec).map_err(|why| anyhow::anyhow!("scene {}: {why}", s.id))?;
    }
    diaphane_generator::verify_package(package, |file| Ok(models.load(file)?)).map_err(|why| anyhow::anyhow!(why))
}
