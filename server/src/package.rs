//! Study packages on disk: `study.json` and, on request, the pre-rendered 2.5D export
//! of every scene in every method (the thesis's image sets); and the check a package
//! passes against the models on disk before it becomes a study.

use std::path::{Path, PathBuf};

use diaphane_generator::StudyPackage;
use diaphane_renderer::files::write_atomically;
use diaphane_renderer::{Engine, ModelRoot, RenderError, Scene};

/// What reading, writing or checking a package failed at.
#[derive(Debug, thiserror::Error)]
pub enum PackageError {
    #[error("{} exists; pass --force to replace it", .0.display())]
    Exists(PathBuf),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{} is {size} bytes; a study package is at most {max}", path.display())]
    TooLarge { path: PathBuf, size: u64, max: usize },
    #[error("in {}: {source}", path.display())]
    Invalid {
        path: PathBuf,
        #[source]
        source: diaphane_generator::GenerateError,
    },
    #[error("rendering scene {scene} with {method}: {source}")]
    Render {
        scene: String,
        method: String,
        #[source]
        source: RenderError,
    },
    #[error(transparent)]
    Write(#[from] RenderError),
    /// A scene the server would not render.
    #[error("scene {scene}: {source}")]
    Limit {
        scene: String,
        #[source]
        source: crate::worker::LimitError,
    },
    /// A scene whose answers are not true for the models on disk.
    #[error(transparent)]
    Unverified(#[from] diaphane_generator::Unverified),
}

/// Writes `package` into `dir`. With `images`, every scene is rendered in every method
/// into `images/<scene>/<method>/` first and the scenes list those files. `study.json`
/// is written last, whole or not at all: a run that fails leaves no package that looks
/// complete. An existing package is replaced only with `force`.
pub fn write_package(
    dir: &Path,
    package: &mut StudyPackage,
    images: Option<&Engine>,
    models: &ModelRoot,
    force: bool,
) -> Result<PathBuf, PackageError> {
    let study = dir.join("study.json");
    if study.exists() && !force {
        return Err(PackageError::Exists(study));
    }
    std::fs::create_dir_all(dir).map_err(|source| PackageError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    if let Some(engine) = images {
        for scene in &mut package.scenes {
            for method in &package.methods {
                let render = |source| PackageError::Render {
                    scene: scene.id.clone(),
                    method: method.name().to_string(),
                    source,
                };
                let spec = method.applied(&scene.spec);
                let resolved = Scene::resolve(spec, models).map_err(render)?;
                let rel = format!("images/{}/{}", scene.id, method.name());
                engine
                    .render_to_dir(&resolved, &dir.join(&rel), false)
                    .map_err(render)?;
                scene
                    .methods
                    .insert(method.name().to_string(), format!("{rel}/composite.png"));
                if scene.normal_map.is_none() {
                    scene.normal_map = Some(format!("{rel}/normals.png"));
                }
            }
        }
    }
    write_atomically(&study, &package.to_json_bytes())?;
    Ok(study)
}

/// Reads a package from its directory or its `study.json`.
pub fn read_package(path: &Path) -> Result<StudyPackage, PackageError> {
    let file = if path.is_dir() {
        path.join("study.json")
    } else {
        path.to_path_buf()
    };
    let io = |source| PackageError::Io {
        path: file.clone(),
        source,
    };
    let meta = std::fs::metadata(&file).map_err(io)?;
    let max = diaphane_generator::package::MAX_PACKAGE_BYTES;
    if meta.len() > max as u64 {
        return Err(PackageError::TooLarge {
            path: file,
            size: meta.len(),
            max,
        });
    }
    let text = std::fs::read_to_string(&file).map_err(io)?;
    StudyPackage::from_json(&text).map_err(|source| PackageError::Invalid { path: file, source })
}

/// Checks a package against the models on disk before it becomes a study: each model
/// must be the very file the package was made from (blake3), and every scene must pass
/// the generator's checks again against the geometry and its stimuli
/// ([`diaphane_generator::verify_package`]), since the ground truth is only true for it
/// and a hand-edited package could carry answers that are not. Every scene must also be
/// within what the server renders ([`crate::worker::check_limits`]).
pub fn verify_against_models(package: &StudyPackage, models: &ModelRoot) -> Result<(), PackageError> {
    for s in &package.scenes {
        crate::worker::check_limits(&s.spec).map_err(|source| PackageError::Limit {
            scene: s.id.clone(),
            source,
        })?;
    }
    diaphane_generator::verify_package(package, |file| Ok(models.load(file)?)).map_err(PackageError::Unverified)
}
