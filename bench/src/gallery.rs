//! `diaphane gallery`: every method preset, every single cue and every shading and colour
//! mode on every shipped model, the parameter sweeps of the thesis's figures 4.1–4.8, and
//! the example scenes, in one HTML contact sheet with the parameters under each image.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use askama::Template;
use diaphane_renderer::modelgen::{Catalogue, CatalogueEntry};
use diaphane_renderer::{ModelRoot, Scene, SceneSpec};
use serde_json::{Map, Value, json};

use diaphane_renderer::Engine;
use diaphane_renderer::engine::load_scene;

/// One image of the sheet, to be rendered.
pub struct CardPlan {
    pub title: String,
    /// What distinguishes this card, printed under the image (the spec's own fields).
    pub params: String,
    pub source: CardSource,
}

pub enum CardSource {
    Spec(String),
    File(PathBuf),
}

pub struct SectionPlan {
    pub id: String,
    pub title: String,
    pub caption: String,
    pub cards: Vec<CardPlan>,
}

/// A rendered card.
pub struct Card {
    pub title: String,
    pub params: String,
    /// What the renderer made of the spec: the opacity expression with every parameter,
    /// the shading model and the layer budget (empty when the card failed).
    pub resolved: String,
    pub dir: String,
    pub error: Option<String>,
    pub width: u32,
    pub height: u32,
    pub layers: String,
    pub time: String,
    /// (layer index, path of its colour image)
    pub layer_links: Vec<(usize, String)>,
}

pub struct Section {
    pub id: String,
    pub title: String,
    pub caption: String,
    pub cards: Vec<Card>,
}

#[derive(Template)]
#[template(path = "gallery.html")]
struct GalleryPage<'a> {
    sections: &'a [Section],
    renderer: &'a str,
    version: &'a str,
    count: usize,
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

/// A section of scene files.
pub fn files_section(id: &str, title: &str, files: &[PathBuf]) -> SectionPlan {
    SectionPlan {
        id: id.into(),
        title: title.into(),
        caption: "Scene specs from the repository, rendered as written.".into(),
        cards: files
            .iter()
            .map(|p| CardPlan {
                title: p
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_default(),
                params: p.display().to_string(),
                source: CardSource::File(p.clone()),
            })
            .collect(),
    }
}

/// The cards of each effect, as (title, the spec fields that make it).
fn method_variants() -> Vec<(&'static str, Value)> {
    ["labels-over", "classic", "ghosting", "opaque"]
        .into_iter()
        .map(|m| (m, json!({"method": m})))
        .collect()
}

fn cue_variants() -> Vec<(&'static str, Value)> {
    vec![
        ("base (classic)", json!({"opacity": "base"})),
        // Drawn by `importance_card`: on a model whose meshes differ in importance.
        ("importance", json!({"opacity": "importance"})),
        ("curvature", json!({"opacity": "curvature(sP=0.25)"})),
        ("light intensity", json!({"opacity": "light"})),
        ("three-point intensity", json!({"opacity": "three_point"})),
        ("distance (linear)", json!({"opacity": "distance(dP=5)"})),
        ("distance fog", json!({"opacity": "fog(dP=5)"})),
        ("Bruckner", json!({"opacity": "bruckner(dP=2, sP=2.5)"})),
    ]
}

fn shading_variants() -> Vec<(&'static str, Value)> {
    vec![
        ("Phong", json!({"shading": {"model": "phong"}})),
        ("Lambert", json!({"shading": {"model": "lambert"}})),
        ("Gooch", json!({"shading": {"model": "gooch"}})),
        ("NPR three-point", json!({"shading": {"model": "npr"}})),
        ("NPR + specular", json!({"shading": {"model": "npr", "specular": true}})),
        ("edges", json!({"edges": {"threshold": 0.4}})),
        ("chromadepth", json!({"colour": {"mode": "chromadepth"}})),
        ("attention", json!({"colour": {"mode": "attention"}})),
        ("selective transparency", json!({"selective_transparency": true})),
    ]
}

/// Parameter sweeps in the manner of the thesis's figures 4.1–4.8 (with our units; see
/// docs/effects.md for how dP maps).
fn figure_variants() -> Vec<(&'static str, &'static str, Vec<Value>)> {
    let npr = json!({"model": "npr"});
    vec![
        (
            "Fig. 4.1",
            "opacity by curvature, shape power sP = 0, 0.25, 0.5, 1.25",
            [0.0, 0.25, 0.5, 1.25]
                .iter()
                .map(|s| json!({"opacity": format!("curvature(sP={s})")}))
                .collect(),
        ),
        (
            "Fig. 4.2",
            "opacity by distance to the next sample (fog), dP = 1, 3, 5, 10",
            [1, 3, 5, 10]
                .iter()
                .map(|d| json!({"opacity": format!("fog(dP={d})")}))
                .collect(),
        ),
        (
            "Fig. 4.3",
            "shape and depth combined: probsum, max, min, and max(probsum(…), importance)",
            ["probsum", "max", "min"]
                .iter()
                .map(|op| json!({"opacity": format!("{op}(curvature(sP=0.25), fog(dP=5))"), "shading": npr}))
                .chain([json!({"opacity": "max(probsum(curvature(sP=0.25), fog(dP=5)), importance)", "shading": npr})])
                .collect(),
        ),
        (
            "Fig. 4.4",
            "NPR shading with distance fog, then with specular highlights from the key light (dP = 5, 12)",
            [5, 12]
                .iter()
                .flat_map(|d| {
                    let o = format!("fog(dP={d})");
                    [
                        json!({"opacity": o, "shading": npr}),
                        json!({"opacity": o, "shading": {"model": "npr", "specular": true}}),
                    ]
                })
                .collect(),
        ),
        (
            "Fig. 4.5",
            "distance fog over the model's own opacity, probsum(base, fog(dP)), then the same with NPR \
             shading; dP = 0, 2, 7 (the thesis's 0, 10, 35 in our depth units). The thesis's top row, \
             dP = 0, is the model without fog: eq. 2.3 gives 1 − e⁰ = 0 there, so fog alone as the \
             opacity would be an empty image, and the fog is a depth factor combined with the \
             model's opacity (thesis 2.4: probabilistic sum by default)",
            [0, 2, 7]
                .iter()
                .flat_map(|d| {
                    let o = format!("probsum(base, fog(dP={d}))");
                    [json!({"opacity": o}), json!({"opacity": o, "shading": npr})]
                })
                .collect(),
        ),
        (
            "Fig. 4.6",
            "Bruckner's context-preserving opacity, dP = 1, 2, 3, sP = 2.5; first row Phong, second row NPR, \
             each after its reference (classic transparency with the same shading)",
            [json!({"model": "phong"}), npr.clone()]
                .iter()
                .flat_map(|shading| {
                    std::iter::once(json!({"shading": shading})).chain(
                        [1, 2, 3]
                            .iter()
                            .map(move |d| json!({"opacity": format!("bruckner(dP={d}, sP=2.5)"), "shading": shading})),
                    )
                })
                .collect(),
        ),
        (
            "Fig. 4.7",
            "classic; selective transparency; + fog; Gooch + fog (α 0.25, β 0.5, blue 0.4, yellow 0.4)",
            vec![
                json!({}),
                json!({"selective_transparency": true}),
                json!({"selective_transparency": true, "opacity": "fog(dP=5)"}),
                json!({"opacity": "fog(dP=5)", "shading": {"model": "gooch", "alpha": 0.25, "beta": 0.5, "blue": 0.4, "yellow": 0.4}}),
            ],
        ),
        (
            "Fig. 4.8",
            "curvature (sP 0.25) and fog by probabilistic sum: attention; NPR; + edges; + specular",
            {
                let o = "probsum(curvature(sP=0.25), fog(dP=5))";
                vec![
                    json!({"opacity": o, "colour": {"mode": "attention"}}),
                    json!({"opacity": o, "shading": npr}),
                    json!({"opacity": o, "shading": npr, "edges": {"threshold": 0.4}}),
                    json!({"opacity": o, "shading": {"model": "npr", "specular": true}, "edges": {"threshold": 0.4}}),
                ]
            },
        ),
    ]
}

/// The colour of a multi-mesh model's inner mesh.
const INNER_COLOUR: [f64; 3] = [0.85, 0.25, 0.2];

/// The base spec of a model's cards: a three-quarter view, and for a model with an inner
/// mesh, the inner mesh opaque red and important (the thesis's head and skull).
fn base_spec(file: &str, meshes: &[String], size: u32) -> Map<String, Value> {
    let mut m = Map::new();
    m.insert("model".into(), json!(format!("models/{file}")));
    m.insert("size".into(), json!([size, size]));
    m.insert(
        "camera".into(),
        json!({"projection": "orthographic", "yaw_deg": 30, "pitch_deg": 15}),
    );
    m.insert("layers".into(), json!({"max": 32}));
    if meshes.len() > 1 {
        m.insert(
            "meshes".into(),
            json!({meshes[1].clone(): {"colour": INNER_COLOUR, "importance": IMPORTANCE_INNER}}),
        );
        m.insert("material".into(), json!({"importance": IMPORTANCE_OUTER}));
    }
    m
}

/// Two labels for the method cards: one at the model's centre (inside it), one in
/// front of it towards the camera and above the other on screen, each a seventh of the
/// bounding radius high.
fn labels_for(scene: &Scene) -> Value {
    let (c, r) = scene.model.bounding_sphere();
    let (yaw, pitch) = (30f64.to_radians(), 15f64.to_radians());
    let towards = [yaw.sin() * pitch.cos(), pitch.sin(), yaw.cos() * pitch.cos()];
    // The camera's up, in model coordinates, for this yaw and pitch.
    let up = [-yaw.sin() * pitch.sin(), pitch.cos(), -yaw.cos() * pitch.sin()];
    let front: Vec<f64> = (0..3).map(|k| c[k] + towards[k] * 0.8 * r + up[k] * 0.3 * r).collect();
    json!([
        {"text": "front", "position": front, "height": r / 7.0, "colour": [0.8, 0.1, 0.1]},
        {"text": "inside", "position": c, "height": r / 7.0, "colour": [0.1, 0.1, 0.8]}
    ])
}

fn with(base: &Map<String, Value>, extra: &Value) -> String {
    let mut m = base.clone();
    if let Value::Object(e) = extra {
        m.extend(e.clone());
    }
    Value::Object(m).to_string()
}

fn params_of(extra: &Value) -> String {
    let params = match extra {
        Value::Object(m) if m.is_empty() => "defaults (classic)".into(),
        other => other.to_string(),
    };
    match card_note(extra) {
        Some(note) => format!("{params} — {note}"),
        None => params,
    }
}

/// What a card's image alone would not say: why it looks as it does.
fn card_note(extra: &Value) -> Option<&'static str> {
    let opacity = extra.get("opacity").and_then(Value::as_str).unwrap_or_default();
    opacity.contains("fog(dP=0)").then_some(
        "dP = 0 is no fog: fog(dP=0) = 1 − e⁰ = 0 for every sample, so the probabilistic sum is \
         the model's own opacity (classic transparency), the thesis's reference row",
    )
}

/// Importances of the two meshes of a multi-mesh model in its `importance` card: the inner
/// structure important, the shell not (the thesis's skull inside the head).
const IMPORTANCE_OUTER: f64 = 0.2;
const IMPORTANCE_INNER: f64 = 1.0;

/// The `importance` card of `entry`. Importance is set per mesh, so on a model with one
/// mesh the cue is a uniform opacity — at the defaults (opacity and importance 0.5) the
/// same image as `base`. Such a model's card shows the cue on `nested`, the catalogue's
/// first multi-mesh model, instead, where it has one (and says so).
fn importance_card(entry: &CatalogueEntry, nested: Option<&CatalogueEntry>, size: u32) -> CardPlan {
    let shown = if entry.meshes.len() > 1 { Some(entry) } else { nested };
    let Some(shown) = shown else {
        let extra = json!({"opacity": "importance"});
        return CardPlan {
            title: format!("{} · importance", entry.name),
            params: format!(
                "{} — one mesh and no multi-mesh model in the catalogue: importance is uniform, \
                 so this is the same image as base at the defaults",
                params_of(&extra)
            ),
            source: CardSource::Spec(with(&base_spec(&entry.file, &entry.meshes, size), &extra)),
        };
    };
    let (outer, inner) = (&shown.meshes[0], &shown.meshes[1]);
    let extra = json!({
        "opacity": "importance",
        "meshes": {
            outer.clone(): {"importance": IMPORTANCE_OUTER},
            inner.clone(): {"colour": INNER_COLOUR, "importance": IMPORTANCE_INNER},
        },
    });
    let base = base_spec(&shown.file, &shown.meshes, size);
    if shown.name == entry.name {
        CardPlan {
            title: format!("{} · importance", entry.name),
            params: params_of(&extra),
            source: CardSource::Spec(with(&base, &extra)),
        }
    } else {
        CardPlan {
            title: format!("{} · importance (on {})", entry.name, shown.name),
            params: format!(
                "{} has one mesh, so importance would be uniform (the same image as base at the \
                 defaults); shown on {}, whose meshes differ: {}",
                entry.name,
                shown.name,
                params_of(&extra)
            ),
            source: CardSource::Spec(with(&base, &extra)),
        }
    }
}

/// The effect sections for the catalogue's models (`only` restricts them by name).
pub fn effect_sections(
    catalogue: &Catalogue,
    models: &ModelRoot,
    only: &[String],
    size: u32,
) -> Result<Vec<SectionPlan>> {
    let entries: Vec<_> = catalogue
        .models
        .iter()
        .filter(|m| only.is_empty() || only.contains(&m.name))
        .collect();
    // From the whole catalogue, so that `only` a single-mesh model still gets it.
    let nested = catalogue.models.iter().find(|m| m.meshes.len() > 1);
    let mut methods = Vec::new();
    let mut cues = Vec::new();
    let mut shading = Vec::new();
    for e in &entries {
        let base = base_spec(&e.file, &e.meshes, size);
        // Place the labels from the resolved model (its bounding sphere).
        let probe = Scene::resolve(SceneSpec::from_json(&Value::Object(base.clone()).to_string())?, models)?;
        let mut labelled = base.clone();
        labelled.insert("labels".into(), labels_for(&probe));
        // The method decides the layer budget (one for `opaque`).
        labelled.remove("layers");
        for (title, extra) in method_variants() {
            methods.push(CardPlan {
                title: format!("{} · {title}", e.name),
                params: params_of(&extra),
                source: CardSource::Spec(with(&labelled, &extra)),
            });
        }
        for (title, extra) in cue_variants() {
            if title == "importance" {
                cues.push(importance_card(e, nested, size));
                continue;
            }
            cues.push(CardPlan {
                title: format!("{} · {title}", e.name),
                params: params_of(&extra),
                source: CardSource::Spec(with(&base, &extra)),
            });
        }
        for (title, extra) in shading_variants() {
            shading.push(CardPlan {
                title: format!("{} · {title}", e.name),
                params: params_of(&extra),
                source: CardSource::Spec(with(&base, &extra)),
            });
        }
    }
    let mut sections = vec![
        SectionPlan {
            id: "methods".into(),
            title: "The study's methods".into(),
            caption: "The four methods of the thesis's chapter 5 as presets, with a label inside each model and one in front of it.".into(),
            cards: methods,
        },
        SectionPlan {
            id: "cues".into(),
            title: "Each cue alone".into(),
            caption: "The opacity of every sample from a single cue (Phong shading).".into(),
            cards: cues,
        },
        SectionPlan {
            id: "shading".into(),
            title: "Shading and colour".into(),
            caption: "Shading models and colour modes over classic transparency.".into(),
            cards: shading,
        },
    ];
    // The figures use the nested protein model when it is there, as the thesis did.
    if let Some(e) = entries.iter().find(|e| e.meshes.len() > 1).or(entries.first()) {
        let base = base_spec(&e.file, &e.meshes, size);
        for (fig, caption, variants) in figure_variants() {
            sections.push(SectionPlan {
                id: fig.to_lowercase().replace([' ', '.'], ""),
                title: format!("{fig} ({})", e.name),
                caption: caption.into(),
                cards: variants
                    .iter()
                    .map(|extra| CardPlan {
                        title: fig.to_string(),
                        params: params_of(extra),
                        source: CardSource::Spec(with(&base, extra)),
                    })
                    .collect(),
            });
        }
    }
    Ok(sections)
}

/// The resolved opacity, shading and budget of a scene, in the spec's own syntax, so a
/// card shows the parameters a preset or default filled in.
pub fn resolved_summary(scene: &Scene) -> String {
    let spec = &scene.spec;
    let mut parts = vec![
        format!(
            "opacity {}",
            spec.opacity
                .as_ref()
                .map(|o| o.to_text())
                .unwrap_or_else(|| "base".into())
        ),
        format!(
            "shading {}",
            spec.shading
                .as_ref()
                .and_then(|s| serde_json::to_string(s).ok())
                .unwrap_or_else(|| "default".into())
        ),
        format!("budget {} layers", scene.layer_budget()),
    ];
    if let Some(e) = &spec.edges {
        parts.push(format!("edges {}", serde_json::to_string(e).unwrap_or_default()));
    }
    if let Some(c) = &spec.colour {
        parts.push(format!("colour {}", serde_json::to_string(c).unwrap_or_default()));
    }
    if spec.selective_transparency {
        parts.push("selective transparency".into());
    }
    if !spec.labels.is_empty() {
        parts.push(format!("{} labels", spec.labels.len()));
    }
    parts.join(" · ")
}

/// Renders every card into `out/<section>/<n>/` and writes `out/index.html`. A card that
/// fails shows its error; the others still render.
pub fn gallery(
    sections: Vec<SectionPlan>,
    models: &ModelRoot,
    engine: &Engine,
    renderer_label: &str,
    out: &Path,
) -> Result<Vec<Section>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut rendered = Vec::new();
    for section in sections {
        let mut cards = Vec::new();
        for (n, card) in section.cards.into_iter().enumerate() {
            let dir = format!("{}/{n:03}", section.id);
            let started = std::time::Instant::now();
            let scene = match &card.source {
                CardSource::File(p) => load_scene(p, models),
                CardSource::Spec(json) => SceneSpec::from_json(json).and_then(|s| Scene::resolve(s, models)),
            };
            let result = scene.and_then(|scene| {
                let resolved = resolved_summary(&scene);
                engine
                    .render_to_dir(&scene, &out.join(&dir), true)
                    .map(|m| (m, resolved))
            });
            let ms = started.elapsed().as_secs_f64() * 1e3;
            cards.push(match result {
                Ok((m, resolved)) => {
                    let s = m.layer_stats;
                    Card {
                        title: card.title,
                        params: card.params,
                        resolved,
                        dir: dir.clone(),
                        error: None,
                        width: m.width,
                        height: m.height,
                        layers: format!(
                            "{} of budget {}{}",
                            s.rendered,
                            s.budget,
                            match (s.complete, s.needed) {
                                (true, _) => ", complete".to_string(),
                                (false, Some(n)) => format!(", cut off (the scene has {n})"),
                                (false, None) => ", cut off".to_string(),
                            }
                        ),
                        time: format!("{ms:.0} ms with export"),
                        layer_links: m.layers.iter().map(|l| (l.index, l.colour.clone())).collect(),
                    }
                }
                Err(e) => {
                    tracing::error!("{}: {e:#}", card.title);
                    Card {
                        title: card.title,
                        params: card.params,
                        dir,
                        resolved: String::new(),
                        error: Some(format!("{e:#}")),
                        width: 0,
                        height: 0,
                        layers: String::new(),
                        time: String::new(),
                        layer_links: Vec::new(),
                    }
                }
            });
        }
        rendered.push(Section {
            id: section.id,
            title: section.title,
            caption: section.caption,
            cards,
        });
    }
    let count = rendered.iter().map(|s| s.cards.len()).sum();
    let page = GalleryPage {
        sections: &rendered,
        renderer: renderer_label,
        version: diaphane_renderer::VERSION,
        count,
    }
    .render()
    .context("rendering the gallery page")?;
    std::fs::write(out.join("index.html"), page).with_context(|| format!("writing {}", out.display()))?;
    std::fs::write(out.join("gallery.css"), include_str!("../../web/static/gallery.css"))?;
    write_methods_strip(&rendered, out)?;
    Ok(rendered)
}

/// The file [`gallery`] writes the four methods on one model into, side by side: the
/// README's first picture (`docs/screens/methods.png` is a copy).
pub const METHODS_STRIP: &str = "methods.png";

/// Pixels between the images of a strip (white, the stimuli's background).
const STRIP_GAP: u32 = 8;

/// Writes [`METHODS_STRIP`]: the first model's four method cards of the "methods"
/// section, each at the size it was rendered (a stimulus is never scaled). Nothing is
/// written when that section is absent or one of its four failed.
fn write_methods_strip(sections: &[Section], out: &Path) -> Result<()> {
    let Some(methods) = sections.iter().find(|s| s.id == "methods") else {
        return Ok(());
    };
    let first = &methods.cards[..methods.cards.len().min(4)];
    if first.len() < 4 || first.iter().any(|c| c.error.is_some()) {
        return Ok(());
    }
    let images = first
        .iter()
        .map(|c| {
            let path = out.join(&c.dir).join("composite.png");
            image::open(&path)
                .with_context(|| format!("reading {}", path.display()))
                .map(|i| i.to_rgba8())
        })
        .collect::<Result<Vec<_>>>()?;
    let path = out.join(METHODS_STRIP);
    side_by_side(&images, STRIP_GAP)
        .save(&path)
        .with_context(|| format!("writing {}", path.display()))
}

/// Images in a row, top-aligned, `gap` white pixels apart and on white where one is
/// shorter than the tallest; every image is copied pixel for pixel.
pub fn side_by_side(images: &[image::RgbaImage], gap: u32) -> image::RgbaImage {
    let width = images.iter().map(|i| i.width()).sum::<u32>() + gap * images.len().saturating_sub(1) as u32;
    let height = images.iter().map(|i| i.height()).max().unwrap_or(0);
    let mut strip = image::RgbaImage::from_pixel(width, height, image::Rgba([255, 255, 255, 255]));
    let mut x = 0;
    for i in images {
        image::imageops::replace(&mut strip, i, x as i64, 0);
        x += i.width() + gap;
    }
    strip
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{Rgba, RgbaImage};

    #[test]
    fn a_strip_copies_each_image_unscaled_with_white_between_and_below() {
        let red = RgbaImage::from_pixel(3, 2, Rgba([255, 0, 0, 255]));
        let blue = RgbaImage::from_pixel(2, 4, Rgba([0, 0, 255, 128]));
        let s = side_by_side(&[red, blue], 1);
        assert_eq!(s.dimensions(), (3 + 1 + 2, 4));
        let white = Rgba([255, 255, 255, 255]);
        for y in 0..4 {
            for x in 0..6 {
                let want = match (x, y) {
                    (0..=2, 0..=1) => Rgba([255, 0, 0, 255]),
                    (4..=5, _) => Rgba([0, 0, 255, 128]),
                    _ => white,
                };
                assert_eq!(*s.get_pixel(x, y), want, "pixel ({x}, {y})");
            }
        }
        assert_eq!(side_by_side(&[], STRIP_GAP).dimensions(), (0, 0));
    }
}
