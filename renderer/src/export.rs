//! Writing the 2.5D stack: `composite.png`, `layers/layer-KK.png`,
//! `layers/depth-KK.png`, `normals.png` and `manifest.json`.
//!
//! Encodings (also in `docs/scene-spec.md`):
//! - layer images are RGBA8 with straight alpha: the layer's shaded colour and the
//!   opacity it was composited with; (0, 0, 0, 0) where the layer has no sample;
//! - depth images are 16-bit grey: 0 = no sample, 1..=65535 map linearly onto
//!   [near, far] of view depth (`view = near + (v − 1) / 65534 · (far − near)`);
//! - next-distance images (`layers/next-KK.png`) are 16-bit grey: 0 = no sample or no
//!   next sample, 1..=65535 map linearly onto [0, 1] of the depth range
//!   (`distance = (v − 1) / 65534`, a fraction of far − near; thesis eq. 2.1);
//! - `normals.png` is 16-bit RGB `n · 0.5 + 0.5` of the first surface's view-space
//!   normal (as modelled; +Z towards the viewer); all zero where there is no surface.

use std::path::{Path, PathBuf};
use std::time::Instant;

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use rayon::prelude::*;
use serde::Serialize;

use crate::composite::quantize;
use crate::error::{RenderError, Result};
use crate::gpu::AdapterSummary;
use crate::layers::{LayerStack, LayerStats};
use crate::scene::Scene;

/// Which renderer produced an image.
#[derive(Clone, Debug, Serialize)]
pub struct RendererInfo {
    /// `"gpu-fragment-list"`, `"gpu-depth-peeling"` or `"cpu-reference"`.
    pub strategy: String,
    /// Why `layers.strategy: "auto"` did not get fragment lists, when it did not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub strategy_note: Option<String>,
    /// GPU only: `"one-pass"` (one geometry pass and one compute pass, nothing per
    /// layer) or `"per-layer"`, and why the scene took it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub path_reason: Option<String>,
    pub adapter: Option<AdapterSummary>,
}

impl RendererInfo {
    /// What a GPU render used.
    pub fn gpu(img: &crate::GpuImage, adapter: &AdapterSummary) -> RendererInfo {
        RendererInfo {
            strategy: strategy_name(img.strategy).into(),
            strategy_note: img.strategy_note.clone(),
            path: Some(img.path.name().into()),
            path_reason: Some(img.path_reason.clone()),
            adapter: Some(adapter.clone()),
        }
    }
}

/// The manifest's name of the strategy a GPU render used.
pub fn strategy_name(s: crate::spec::LayerStrategy) -> &'static str {
    match s {
        crate::spec::LayerStrategy::FragmentList => "gpu-fragment-list",
        _ => "gpu-depth-peeling",
    }
}

/// What the exporter needs from either renderer.
pub struct Output<'a> {
    pub composite_rgba8: &'a [u8],
    pub stack: &'a LayerStack,
    pub stats: LayerStats,
    pub renderer: RendererInfo,
    /// Stage name → milliseconds, as measured by the renderer; `None` records no
    /// timings at all (not even the encoding's), so that the same render writes the same
    /// manifest bytes (study packages).
    pub timings: Option<Vec<(String, f64)>>,
}

#[derive(Clone, Debug, Serialize)]
pub struct LayerFiles {
    pub index: usize,
    pub colour: String,
    pub depth: String,
    /// Distance from each sample to the next along its ray (16-bit, see module docs).
    pub next: String,
    /// Pixels with a sample in this layer.
    pub coverage: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct MeshInfo {
    pub id: usize,
    pub name: String,
    pub triangles: usize,
    pub degenerate_triangles: usize,
    pub normals_from_file: bool,
    pub visible: bool,
    pub colour: [f64; 3],
    pub opacity: f64,
    pub importance: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Manifest {
    pub renderer_version: String,
    pub scene_hash: String,
    pub width: u32,
    pub height: u32,
    pub renderer: RendererInfo,
    pub composite: String,
    pub normals: String,
    pub layers: Vec<LayerFiles>,
    pub layer_stats: LayerStats,
    /// Column-major 4×4 matrices, wgpu conventions (NDC z in [0, 1], +Y up in NDC,
    /// pixel (0, 0) top-left, pixel centres at +0.5).
    pub model_matrix: [f64; 16],
    pub view_matrix: [f64; 16],
    pub projection_matrix: [f64; 16],
    pub projection: crate::spec::Projection,
    /// View depths of the clip planes; depth images map [near, far] linearly.
    pub near: f64,
    pub far: f64,
    /// Hits closer than this (fraction of far − near) form one sample.
    pub depth_merge_epsilon: f32,
    pub model: ModelInfo,
    pub meshes: Vec<MeshInfo>,
    /// Every label: its text, mesh id, placement and its bounding box on screen.
    pub labels: Vec<crate::labels::PlacedLabel>,
    /// Stage → milliseconds, including `encode` for writing these files.
    pub timings_ms: serde_json::Map<String, serde_json::Value>,
    /// The scene spec with every default filled in.
    pub scene: crate::spec::SceneSpec,
}

#[derive(Clone, Debug, Serialize)]
pub struct ModelInfo {
    pub source: String,
    pub content_hash: String,
    pub triangles: usize,
    pub vertices: usize,
    pub bounding_sphere_centre: [f64; 3],
    pub bounding_sphere_radius: f64,
}

/// PNG encoding tuned for speed: fast deflate and the `Sub` filter. Measured on 512²
/// composites (`diaphane bench png`, docs/benchmarks.md): `Adaptive` takes ~1.6× as
/// long for files ~12 % smaller, default deflate ~30× as long.
pub fn encode_png(path: &Path, bytes: &[u8], width: u32, height: u32, colour: ExtendedColorType) -> Result<()> {
    let file = std::fs::File::create(path).map_err(|e| RenderError::io(path, e))?;
    let writer = std::io::BufWriter::new(file);
    PngEncoder::new_with_quality(writer, CompressionType::Fast, FilterType::Sub)
        .write_image(bytes, width, height, colour)
        .map_err(|e| RenderError::Encode {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
}

/// Encodes an RGBA8 image to PNG bytes in memory (for serving stimuli).
pub fn png_bytes(rgba8: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Sub)
        .write_image(rgba8, width, height, ExtendedColorType::Rgba8)
        .map_err(|e| RenderError::Encode {
            path: PathBuf::from("<memory>"),
            message: e.to_string(),
        })?;
    Ok(out)
}

/// Encodes an RGBA8 image to JPEG bytes at `quality` (1–100), its alpha dropped: the
/// studio's lossy frames while dragging (a preview, never a stimulus; its still is the
/// PNG). Quality is clamped to 1–100.
pub fn jpeg_bytes(rgba8: &[u8], width: u32, height: u32, quality: u8) -> Result<Vec<u8>> {
    let rgb: Vec<u8> = rgba8.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality.clamp(1, 100))
        .write_image(&rgb, width, height, ExtendedColorType::Rgb8)
        .map_err(|e| RenderError::Encode {
            path: PathBuf::from("<memory>"),
            message: e.to_string(),
        })?;
    Ok(out)
}

pub fn depth_to_u16(depth: f32, covered: bool) -> u16 {
    if !covered {
        return 0;
    }
    1 + (depth.clamp(0.0, 1.0) as f64 * 65534.0).round() as u16
}

/// Next-sample distance (normalised, in [0, 1]) → 16 bits: 0 = no next sample,
/// 1..=65535 linear over [0, 1].
pub fn distance_to_u16(d: f32) -> u16 {
    if !(d >= 0.0) {
        return 0;
    }
    1 + (d.min(1.0) as f64 * 65534.0).round() as u16
}

pub fn normal_to_u16(c: f32) -> u16 {
    let v = (c * 0.5 + 0.5).clamp(0.0, 1.0);
    (v as f64 * 65535.0).round() as u16
}

/// Refuses a stack with NaN or infinity rather than encoding it as a plausible value:
/// the renderers guard every operation, so a non-finite value is a bug to report.
fn check_finite(stack: &LayerStack) -> Result<()> {
    for (k, l) in stack.layers.iter().enumerate() {
        let bad = l
            .depth
            .iter()
            .position(|v| !v.is_finite())
            .or_else(|| l.next.iter().position(|v| !v.is_finite()))
            .or_else(|| l.normal.iter().position(|n| n.iter().any(|v| !v.is_finite())))
            .or_else(|| l.rgba.iter().position(|c| c.iter().any(|v| !v.is_finite())));
        if let Some(i) = bad {
            return Err(RenderError::Gpu(format!(
                "layer {k} has a non-finite value at pixel ({}, {}); nothing was written",
                i % stack.width.max(1) as usize,
                i / stack.width.max(1) as usize
            )));
        }
    }
    Ok(())
}

/// Removes layer files of an earlier, deeper render into the same directory, so that
/// the directory holds exactly what the new manifest lists. Only our own file names
/// (`layer-NN.png`, `depth-NN.png`, `next-NN.png`) are touched.
fn remove_stale_layers(layers_dir: &Path) -> Result<()> {
    let entries = std::fs::read_dir(layers_dir).map_err(|e| RenderError::io(layers_dir, e))?;
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        let ours = ["layer-", "depth-", "next-"].iter().any(|p| {
            name.strip_prefix(p)
                .and_then(|rest| rest.strip_suffix(".png"))
                .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
        });
        if ours {
            let path = entry.path();
            std::fs::remove_file(&path).map_err(|e| RenderError::io(&path, e))?;
        }
    }
    Ok(())
}

/// Writes every file of the stack into `dir` and returns the manifest (also written).
pub fn write(dir: &Path, scene: &Scene, r: &Output<'_>) -> Result<Manifest> {
    let (w, h) = (scene.width(), scene.height());
    check_finite(r.stack)?;
    let layers_dir = dir.join("layers");
    std::fs::create_dir_all(&layers_dir).map_err(|e| RenderError::io(&layers_dir, e))?;
    remove_stale_layers(&layers_dir)?;
    let start = Instant::now();

    enum Job<'a> {
        Composite,
        Normals,
        Colour(usize, &'a crate::layers::Layer),
        Depth(usize, &'a crate::layers::Layer),
        Next(usize, &'a crate::layers::Layer),
    }
    let mut jobs = vec![Job::Composite, Job::Normals];
    for (k, layer) in r.stack.layers.iter().enumerate() {
        jobs.push(Job::Colour(k, layer));
        jobs.push(Job::Depth(k, layer));
        jobs.push(Job::Next(k, layer));
    }
    let name = |k: usize, kind: &str| format!("layers/{kind}-{k:02}.png");
    jobs.par_iter()
        .map(|job| match job {
            Job::Composite => encode_png(
                &dir.join("composite.png"),
                r.composite_rgba8,
                w,
                h,
                ExtendedColorType::Rgba8,
            ),
            Job::Normals => {
                let mut px: Vec<u16> = vec![0; (w * h * 3) as usize];
                if let Some(first) = r.stack.layers.first() {
                    for i in 0..(w * h) as usize {
                        if first.covered(i) {
                            for c in 0..3 {
                                px[3 * i + c] = normal_to_u16(first.normal[i][c]);
                            }
                        }
                    }
                }
                encode_png(
                    &dir.join("normals.png"),
                    bytemuck::cast_slice(&px),
                    w,
                    h,
                    ExtendedColorType::Rgb16,
                )
            }
            Job::Colour(k, layer) => {
                let bytes: Vec<u8> = layer.rgba.iter().flat_map(|c| c.map(|v| quantize(v as f64))).collect();
                encode_png(&dir.join(name(*k, "layer")), &bytes, w, h, ExtendedColorType::Rgba8)
            }
            Job::Depth(k, layer) => {
                let px: Vec<u16> = (0..(w * h) as usize)
                    .map(|i| depth_to_u16(layer.depth[i], layer.covered(i)))
                    .collect();
                encode_png(
                    &dir.join(name(*k, "depth")),
                    bytemuck::cast_slice(&px),
                    w,
                    h,
                    ExtendedColorType::L16,
                )
            }
            Job::Next(k, layer) => {
                let px: Vec<u16> = (0..(w * h) as usize).map(|i| distance_to_u16(layer.next[i])).collect();
                encode_png(
                    &dir.join(name(*k, "next")),
                    bytemuck::cast_slice(&px),
                    w,
                    h,
                    ExtendedColorType::L16,
                )
            }
        })
        .collect::<Result<Vec<()>>>()?;
    let encode_ms = start.elapsed().as_secs_f64() * 1e3;

    let mut timings_ms = serde_json::Map::new();
    if let Some(timings) = &r.timings {
        for (k, v) in timings {
            timings_ms.insert(k.clone(), serde_json::json!(round3(*v)));
        }
        timings_ms.insert("encode".into(), serde_json::json!(round3(encode_ms)));
    }
    let cam = &scene.camera;
    let (centre, radius) = scene.model.bounding_sphere();
    let manifest = Manifest {
        renderer_version: crate::VERSION.to_string(),
        scene_hash: scene.content_hash.clone(),
        width: w,
        height: h,
        renderer: r.renderer.clone(),
        composite: "composite.png".into(),
        normals: "normals.png".into(),
        layers: r
            .stack
            .layers
            .iter()
            .enumerate()
            .map(|(k, l)| LayerFiles {
                index: k,
                colour: name(k, "layer"),
                depth: name(k, "depth"),
                next: name(k, "next"),
                coverage: l.coverage(),
            })
            .collect(),
        layer_stats: r.stats,
        model_matrix: cam.model.to_cols_array(),
        view_matrix: cam.view.to_cols_array(),
        projection_matrix: cam.projection_matrix.to_cols_array(),
        projection: cam.projection,
        near: cam.near,
        far: cam.far,
        depth_merge_epsilon: crate::layers::DEPTH_MERGE_EPSILON,
        model: ModelInfo {
            source: scene.model.source.clone(),
            content_hash: scene.model.content_hash.clone(),
            triangles: scene.model.triangle_count(),
            vertices: scene.model.vertex_count(),
            bounding_sphere_centre: centre,
            bounding_sphere_radius: radius,
        },
        meshes: scene
            .model
            .meshes
            .iter()
            .zip(&scene.materials)
            .enumerate()
            .map(|(id, (m, mat))| MeshInfo {
                id,
                name: m.name.clone(),
                triangles: m.triangles.len(),
                degenerate_triangles: m.degenerate_triangles(),
                normals_from_file: m.normals_from_file,
                visible: mat.visible,
                colour: mat.colour,
                opacity: mat.opacity,
                importance: mat.importance,
            })
            .collect(),
        labels: scene.labels.clone(),
        timings_ms,
        scene: scene.spec.clone(),
    };
    let path = dir.join("manifest.json");
    let text = serde_json::to_string_pretty(&manifest).expect("manifest serialises");
    std::fs::write(&path, text).map_err(|e| RenderError::io(&path, e))?;
    Ok(manifest)
}

fn round3(v: f64) -> f64 {
    (v * 1000.0).round() / 1000.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lossy_frame_is_a_jpeg_of_the_image_and_close_to_it() {
        // A smooth gradient, as a shaded surface is: JPEG at the studio's quality keeps
        // it within a few levels; the alpha is dropped, the size kept.
        let (w, h) = (64u32, 48u32);
        let rgba: Vec<u8> = (0..w * h)
            .flat_map(|i| {
                let (x, y) = (i % w, i / w);
                [(x * 4) as u8, (y * 5) as u8, 128, 200]
            })
            .collect();
        let jpeg = jpeg_bytes(&rgba, w, h, 80).unwrap();
        assert_eq!(&jpeg[..2], &[0xFF, 0xD8], "a JPEG's start of image");
        let back = image::load_from_memory_with_format(&jpeg, image::ImageFormat::Jpeg)
            .unwrap()
            .to_rgb8();
        assert_eq!(back.dimensions(), (w, h));
        let err: f64 = back
            .pixels()
            .zip(rgba.chunks_exact(4))
            .map(|(a, b)| (0..3).map(|c| (f64::from(a[c]) - f64::from(b[c])).abs()).sum::<f64>() / 3.0)
            .sum::<f64>()
            / f64::from(w * h);
        assert!(err < 3.0, "mean error {err} levels");
        // The edges: one pixel, and qualities outside 1–100 clamped rather than refused.
        assert!(jpeg_bytes(&[9, 9, 9, 255], 1, 1, 0).is_ok());
        assert!(jpeg_bytes(&[9, 9, 9, 255], 1, 1, 255).is_ok());
    }

    #[test]
    fn depth_encoding_reserves_zero_for_no_sample() {
        assert_eq!(depth_to_u16(0.5, false), 0);
        assert_eq!(depth_to_u16(0.0, true), 1);
        assert_eq!(depth_to_u16(1.0, true), 65535);
        assert_eq!(depth_to_u16(2.0, true), 65535);
    }

    #[test]
    fn normal_encoding_maps_minus_one_to_one_onto_the_full_range() {
        assert_eq!(normal_to_u16(-1.0), 0);
        assert_eq!(normal_to_u16(1.0), 65535);
        assert_eq!(normal_to_u16(0.0), 32768);
    }

    #[test]
    fn non_finite_values_are_refused_not_encoded() {
        let mut stack = LayerStack {
            width: 2,
            height: 1,
            layers: vec![crate::layers::Layer::empty(2)],
        };
        assert!(check_finite(&stack).is_ok());
        stack.layers[0].normal[1][2] = f32::NAN;
        let e = check_finite(&stack).unwrap_err().to_string();
        assert!(e.contains("layer 0") && e.contains("(1, 0)"), "{e}");
    }

    #[test]
    fn stale_layer_files_are_removed_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        for f in [
            "layer-07.png",
            "depth-12.png",
            "next-03.png",
            "notes.txt",
            "layer-x.png",
            "my-depth-01.png",
        ] {
            std::fs::write(dir.path().join(f), b"x").unwrap();
        }
        remove_stale_layers(dir.path()).unwrap();
        let mut left: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        left.sort();
        assert_eq!(left, ["layer-x.png", "my-depth-01.png", "notes.txt"]);
    }

    #[test]
    fn distance_encoding_reserves_zero_for_no_next_sample() {
        assert_eq!(distance_to_u16(crate::layers::NO_NEXT), 0);
        assert_eq!(distance_to_u16(0.0), 1);
        assert_eq!(distance_to_u16(1.0), 65535);
        assert_eq!(distance_to_u16(f32::NAN), 0);
    }
}
