//! `diaphane gallery`: every example scene rendered into an HTML contact sheet with
//! the parameters under each image, so a person can compare them side by side.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use askama::Template;
use diaphane_renderer::ModelRoot;

use crate::render::{Engine, load_scene, render_to_dir};

pub struct Entry {
    pub name: String,
    pub error: Option<String>,
    pub width: u32,
    pub height: u32,
    pub model: String,
    pub triangles: usize,
    pub camera: String,
    pub layers: String,
    pub materials: String,
    pub time: String,
    /// (layer index, path of its colour image)
    pub layer_links: Vec<(usize, String)>,
}

#[derive(Template)]
#[template(path = "gallery.html")]
struct GalleryPage<'a> {
    entries: &'a [Entry],
    renderer: &'a str,
    version: &'a str,
}

/// The scene files of a directory, sorted by name.
pub fn scene_files(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    files.sort();
    Ok(files)
}

/// Renders every scene of `scenes` into `out/<name>/` and writes `out/index.html`.
/// A scene that fails is shown with its error; the others still render.
pub fn gallery(
    scenes: &[PathBuf],
    models: &ModelRoot,
    engine: &Engine<'_>,
    renderer_label: &str,
    out: &Path,
) -> Result<Vec<Entry>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut entries = Vec::new();
    for path in scenes {
        let name = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let started = std::time::Instant::now();
        let result = load_scene(path, models).and_then(|scene| {
            let manifest = render_to_dir(&scene, engine, &out.join(&name))?;
            Ok((scene, manifest))
        });
        let ms = started.elapsed().as_secs_f64() * 1e3;
        let entry = match result {
            Ok((scene, m)) => {
                let c = &scene.spec.camera;
                let stats = m.layer_stats;
                Entry {
                    name: name.clone(),
                    error: None,
                    width: m.width,
                    height: m.height,
                    model: scene.spec.model.clone(),
                    triangles: m.model.triangles,
                    camera: format!(
                        "{:?}, yaw {}°, pitch {}°, roll {}°, zoom {}",
                        c.projection, c.yaw_deg, c.pitch_deg, c.roll_deg, c.zoom
                    )
                    .to_lowercase(),
                    layers: format!(
                        "{} of budget {}{}",
                        stats.rendered,
                        stats.budget,
                        if stats.complete {
                            ", complete".to_string()
                        } else {
                            ", cut off by the budget".to_string()
                        }
                    ),
                    materials: m
                        .meshes
                        .iter()
                        .map(|mesh| {
                            format!(
                                "{}: opacity {}{}",
                                mesh.name,
                                mesh.opacity,
                                if mesh.visible { "" } else { " (hidden)" }
                            )
                        })
                        .collect::<Vec<_>>()
                        .join("; "),
                    time: format!("{ms:.0} ms including export"),
                    layer_links: m.layers.iter().map(|l| (l.index, l.colour.clone())).collect(),
                }
            }
            Err(e) => {
                tracing::error!("{}: {e:#}", path.display());
                Entry {
                    name: name.clone(),
                    error: Some(format!("{e:#}")),
                    width: 0,
                    height: 0,
                    model: String::new(),
                    triangles: 0,
                    camera: String::new(),
                    layers: String::new(),
                    materials: String::new(),
                    time: String::new(),
                    layer_links: Vec::new(),
                }
            }
        };
        entries.push(entry);
    }
    let page = GalleryPage {
        entries: &entries,
        renderer: renderer_label,
        version: diaphane_renderer::VERSION,
    }
    .render()
    .context("rendering the gallery page")?;
    std::fs::write(out.join("index.html"), page).with_context(|| format!("writing {}", out.display()))?;
    std::fs::write(out.join("gallery.css"), include_str!("../../web/static/gallery.css"))?;
    Ok(entries)
}
