//! Wavefront OBJ loading.
//!
//! tobj does the parsing, grouping and triangulation. Before it runs, a line-by-line
//! check rejects everything that tobj would either reject without saying where
//! (its errors carry no line number), accept silently (NaN coordinates), or panic on
//! (some out-of-range relative indices overflow its index arithmetic). After the
//! check, tobj cannot fail on the file, so every error a person sees names a line.

use std::collections::HashMap;
use std::io::Cursor;
use std::path::Path;

use super::{Mesh, Model, area_weighted_normals, normalize_or};
use crate::error::{RenderError, Result};

/// Largest OBJ file the loader reads (bytes).
pub const MAX_OBJ_BYTES: u64 = 2 << 30;
/// Largest number of triangles after triangulation.
pub const MAX_TRIANGLES: usize = 20_000_000;

/// Loads an OBJ file; each object/group becomes one [`Mesh`].
pub fn load_obj(path: &Path) -> Result<Model> {
    let meta = std::fs::metadata(path).map_err(|e| model_err(path, None, format!("cannot read: {e}")))?;
    if meta.len() > MAX_OBJ_BYTES {
        return Err(model_err(
            path,
            None,
            format!("file is {} bytes; the limit is {MAX_OBJ_BYTES}", meta.len()),
        ));
    }
    let bytes = std::fs::read(path).map_err(|e| model_err(path, None, format!("cannot read: {e}")))?;
    load_obj_bytes(&bytes, path)
}

/// Loads OBJ text already in memory; `file` is used in error messages.
pub fn load_obj_bytes(bytes: &[u8], file: &Path) -> Result<Model> {
    let summary = check(bytes, file)?;
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are not used (colours come from the scene spec); never open MTL files.
    let (models, _) = tobj::load_obj_buf(&mut Cursor::new(bytes), &options, |_| Ok(Default::default()))
        .map_err(|e| model_err(file, None, format!("unreadable OBJ ({e})")))?;

    let origin = recentring_origin(&models, file)?;
    let mut meshes: Vec<Mesh> = Vec::new();
    let mut by_name: HashMap<String, usize> = HashMap::new();
    for m in models {
        let name = if m.name == "unnamed_object" && !summary.has_names {
            "default".to_string()
        } else {
            m.name.clone()
        };
        let part = convert(&m.mesh, origin);
        if part.triangles.is_empty() {
            continue;
        }
        match by_name.get(&name) {
            // tobj starts a new model at each `usemtl`; rejoin the parts of one group.
            Some(&i) => append(&mut meshes[i], part),
            None => {
                by_name.insert(name.clone(), meshes.len());
                meshes.push(Mesh { name, ..part });
            }
        }
    }
    if meshes.is_empty() {
        return Err(model_err(
            file,
            None,
            "no triangles (the file has no faces with three or more vertices)",
        ));
    }
    Ok(Model {
        source: file.display().to_string(),
        origin,
        meshes,
        content_hash: blake3::hash(bytes).to_hex().to_string(),
    })
}

fn model_err(file: &Path, line: Option<usize>, message: impl Into<String>) -> RenderError {
    RenderError::Model {
        file: file.to_path_buf(),
        line,
        message: message.into(),
    }
}

struct Summary {
    has_names: bool,
}

/// Validates the file line by line, with the same rules tobj applies plus the checks
/// it lacks. Indices must refer to elements defined on earlier lines, as the OBJ
/// format specifies.
fn check(bytes: &[u8], file: &Path) -> Result<Summary> {
    let mut counts = Counts::default();
    let mut coloured_vertices = 0usize;
    let mut triangles = 0usize;
    let mut has_names = false;
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let line_no = i + 1;
        let err = |msg: String| model_err(file, Some(line_no), msg);
        let line = std::str::from_utf8(raw).map_err(|_| err("line is not UTF-8 text".into()))?;
        let mut words = line.split_whitespace();
        let Some(keyword) = words.next() else { continue };
        let args: Vec<&str> = words.collect();
        match keyword {
            "v" => {
                let n = args.len();
                if !(n == 3 || n == 4 || n == 6) {
                    return Err(err(format!(
                        "a vertex needs x y z, x y z w or x y z r g b; got {n} values"
                    )));
                }
                let values = numbers(&args, &err)?;
                if n == 4 {
                    // tobj divides x, y, z by w (in f64); refuse what that would overflow.
                    let w = values[3];
                    if w == 0.0 {
                        return Err(err("vertex weight w is 0".into()));
                    }
                    if values[..3].iter().any(|v| !((v / w).abs() <= f32::MAX as f64)) {
                        return Err(err(format!("x, y, z divided by the weight w = {w} are not finite")));
                    }
                }
                if n == 6 {
                    coloured_vertices += 1;
                }
                counts.v += 1;
            }
            "vt" => {
                if !(2..=3).contains(&args.len()) {
                    return Err(err(format!(
                        "a texture coordinate needs 2 or 3 values, got {}",
                        args.len()
                    )));
                }
                numbers(&args, &err)?;
                counts.vt += 1;
            }
            "vn" => {
                if args.len() != 3 {
                    return Err(err(format!("a normal needs 3 values, got {}", args.len())));
                }
                numbers(&args, &err)?;
                counts.vn += 1;
            }
            "f" | "l" => {
                let min = if keyword == "f" { 3 } else { 2 };
                if args.len() < min {
                    return Err(err(format!(
                        "`{keyword}` needs at least {min} vertices, got {}",
                        args.len()
                    )));
                }
                for a in &args {
                    check_reference(a, &counts).map_err(|m| err(format!("vertex reference `{a}`: {m}")))?;
                }
                if keyword == "f" {
                    triangles += args.len() - 2;
                    if triangles > MAX_TRIANGLES {
                        return Err(err(format!("more than {MAX_TRIANGLES} triangles")));
                    }
                }
            }
            "usemtl" if args.is_empty() => return Err(err("`usemtl` without a material name".into())),
            "o" | "g" => has_names = true,
            _ => {}
        }
    }
    if coloured_vertices != 0 && coloured_vertices != counts.v {
        return Err(model_err(
            file,
            None,
            format!(
                "{coloured_vertices} of {} vertices have colours; either all or none must",
                counts.v
            ),
        ));
    }
    Ok(Summary { has_names })
}

#[derive(Default)]
struct Counts {
    v: usize,
    vt: usize,
    vn: usize,
}

fn numbers(args: &[&str], err: &dyn Fn(String) -> RenderError) -> Result<Vec<f64>> {
    args.iter()
        .map(|a| match a.parse::<f64>() {
            // Parsed in f64 (detail far from the origin survives until recentring); the
            // renderer's f32 must still hold every value.
            Ok(v) if v.is_finite() && v.abs() > f32::MAX as f64 => Err(err(format!(
                "`{a}` is not finite in f32, which the renderer draws in (beyond ±{:e})",
                f32::MAX
            ))),
            Ok(v) if v.is_finite() => Ok(v),
            Ok(v) => Err(err(format!("`{a}` is not a finite number ({v})"))),
            Err(_) => Err(err(format!("`{a}` is not a number"))),
        })
        .collect()
}

/// What is wrong with one vertex reference of a face.
#[derive(Debug, thiserror::Error)]
enum BadReference {
    #[error("has more than three parts")]
    TooManyParts,
    #[error("has no vertex index")]
    NoVertex,
    #[error("{what} index `{part}` is not an integer")]
    NotAnInteger { what: &'static str, part: String },
    #[error("{what} index 0 (OBJ indices start at 1)")]
    Zero { what: &'static str },
    #[error("{what} index {index} is out of range: {defined} defined so far")]
    OutOfRange {
        what: &'static str,
        index: i64,
        defined: usize,
    },
}

/// Checks one `v`, `v/vt`, `v//vn` or `v/vt/vn` reference.
fn check_reference(reference: &str, counts: &Counts) -> std::result::Result<(), BadReference> {
    let parts: Vec<&str> = reference.split('/').collect();
    if parts.len() > 3 {
        return Err(BadReference::TooManyParts);
    }
    let kinds = [
        ("vertex", counts.v),
        ("texture coordinate", counts.vt),
        ("normal", counts.vn),
    ];
    for (k, part) in parts.iter().enumerate() {
        let (what, defined) = kinds[k];
        if part.is_empty() {
            if k == 0 {
                return Err(BadReference::NoVertex);
            }
            continue;
        }
        let index: i64 = part.parse().map_err(|_| BadReference::NotAnInteger {
            what,
            part: part.to_string(),
        })?;
        let ok = match index {
            0 => return Err(BadReference::Zero { what }),
            i if i > 0 => (i as u64) <= defined as u64,
            i => i.unsigned_abs() <= defined as u64,
        };
        if !ok {
            return Err(BadReference::OutOfRange { what, index, defined });
        }
    }
    Ok(())
}

/// Fewest distinct f64 values across a model's extent that it is accepted with: an
/// f32 model keeps 2^24 across itself, so a model whose file cannot say as much, even
/// in f64, has lost detail that recentring cannot restore.
pub const MIN_STEPS_ACROSS: f64 = (1u64 << 24) as f64;

/// The point the model's positions are stored relative to: the centre of the bounds of
/// every vertex, in f64. Positions are parsed in f64 (tobj's `use_f64`), recentred on it
/// and only then rounded to f32, so a model translated by 10^8 renders as the model
/// does (f32 holds 24 bits: at 10^8 its spacing is 8). Refuses, with the figures, a
/// model whose extent is too small for f64 itself at its distance from the origin.
fn recentring_origin(models: &[tobj::Model], file: &Path) -> Result<[f64; 3]> {
    let mut min = [f64::INFINITY; 3];
    let mut max = [f64::NEG_INFINITY; 3];
    for p in models.iter().flat_map(|m| m.mesh.positions.chunks_exact(3)) {
        for k in 0..3 {
            min[k] = min[k].min(p[k]);
            max[k] = max[k].max(p[k]);
        }
    }
    if !(min[0] <= max[0]) {
        return Ok([0.0; 3]);
    }
    let origin = [0, 1, 2].map(|k| 0.5 * min[k] + 0.5 * max[k]);
    let extent = (0..3).map(|k| max[k] - min[k]).fold(0.0, f64::max);
    let farthest = (0..3).map(|k| min[k].abs().max(max[k].abs())).fold(0.0, f64::max);
    // The spacing of f64 at the farthest coordinate.
    let ulp = farthest * f64::EPSILON;
    if extent > 0.0 && extent < MIN_STEPS_ACROSS * ulp {
        return Err(model_err(
            file,
            None,
            format!(
                "the model is {extent:.3e} across but lies {farthest:.3e} from the origin: even f64 holds only \
                 {:.0} distinct positions across it (at least {MIN_STEPS_ACROSS:.0} are needed); \
                 move it nearer the origin in the file",
                extent / ulp
            ),
        ));
    }
    Ok(origin)
}

/// Converts one tobj mesh. Vertices are unique (position, normal) pairs when the file
/// has normals for every face vertex; otherwise positions, with area-weighted normals
/// computed over the shared positions (so UV seams do not split the shading).
fn convert(m: &tobj::Mesh, origin: [f64; 3]) -> Mesh {
    // Recentred in f64, and only then rounded to f32 (see `recentring_origin`).
    let positions: Vec<[f32; 3]> = m
        .positions
        .chunks_exact(3)
        .map(|p| [0, 1, 2].map(|k| (p[k] - origin[k]) as f32))
        .collect();
    let pos_triangles: Vec<[u32; 3]> = m.indices.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect();
    let computed = area_weighted_normals(&positions, &pos_triangles, [0.0, 0.0, 1.0]);
    let file_normals = !m.normals.is_empty() && m.normal_indices.len() == m.indices.len();
    if !file_normals {
        return Mesh {
            name: String::new(),
            positions,
            normals: computed,
            triangles: pos_triangles,
            normals_from_file: false,
        };
    }
    let mut vertex_of: HashMap<(u32, u32), u32> = HashMap::new();
    let mut out = Mesh {
        name: String::new(),
        positions: Vec::new(),
        normals: Vec::new(),
        triangles: Vec::with_capacity(pos_triangles.len()),
        normals_from_file: true,
    };
    let mut corner = |p: u32, n: u32, out: &mut Mesh| -> u32 {
        *vertex_of.entry((p, n)).or_insert_with(|| {
            let fallback = computed[p as usize];
            let v = m.normals.get(3 * n as usize..3 * n as usize + 3);
            let normal = match v {
                Some(v) => normalize_or([v[0], v[1], v[2]], fallback),
                None => fallback,
            };
            out.positions.push(positions[p as usize]);
            out.normals.push(normal);
            (out.positions.len() - 1) as u32
        })
    };
    for (t, nt) in m.indices.chunks_exact(3).zip(m.normal_indices.chunks_exact(3)) {
        let tri = [0, 1, 2].map(|k| corner(t[k], nt[k], &mut out));
        out.triangles.push(tri);
    }
    out
}

fn append(into: &mut Mesh, part: Mesh) {
    let offset = into.positions.len() as u32;
    into.positions.extend(part.positions);
    into.normals.extend(part.normals);
    into.triangles
        .extend(part.triangles.into_iter().map(|t| t.map(|i| i + offset)));
    into.normals_from_file &= part.normals_from_file;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Model> {
        load_obj_bytes(text.as_bytes(), Path::new("test.obj"))
    }

    fn error(text: &str) -> (Option<usize>, String) {
        match load(text) {
            Err(RenderError::Model { line, message, .. }) => (line, message),
            other => panic!("expected a model error, got {other:?}"),
        }
    }

    const QUAD: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\n";

    #[test]
    fn a_quad_becomes_two_triangles_with_computed_normals() {
        let m = load(&format!("{QUAD}f 1 2 3 4\n")).unwrap();
        assert_eq!(m.meshes.len(), 1);
        assert_eq!(m.meshes[0].name, "default");
        assert_eq!(m.triangle_count(), 2);
        assert!(!m.meshes[0].normals_from_file);
        for n in &m.meshes[0].normals {
            assert_eq!(*n, [0.0, 0.0, 1.0]);
        }
    }

    #[test]
    fn objects_and_groups_are_separate_meshes_and_usemtl_parts_rejoin() {
        let text = format!("{QUAD}o shell\nf 1 2 3\nusemtl red\nf 1 3 4\ng skull\nf -4 -3 -2\n");
        let m = load(&text).unwrap();
        let names: Vec<_> = m.meshes.iter().map(|m| m.name.as_str()).collect();
        assert_eq!(names, ["shell", "skull"]);
        assert_eq!(m.meshes[0].triangles.len(), 2);
        assert_eq!(m.meshes[1].triangles.len(), 1);
    }

    #[test]
    fn file_normals_are_used_and_normalised_and_zero_ones_replaced() {
        let text = format!("{QUAD}vn 0 0 2\nvn 0 0 0\nf 1//1 2//1 3//2\n");
        let m = load(&text).unwrap();
        let mesh = &m.meshes[0];
        assert!(mesh.normals_from_file);
        for n in &mesh.normals {
            assert_eq!(*n, [0.0, 0.0, 1.0]);
        }
    }

    #[test]
    fn errors_name_the_line() {
        let cases = [
            ("v 0 0 0\nv 1 nan 0\n", 2, "finite"),
            ("v 0 0 0\nv 1 inf 0\n", 2, "finite"),
            ("v 0 0 1e39\n", 1, "finite"),
            ("v 0 0\n", 1, "x y z"),
            ("v 0 0 x\n", 1, "not a number"),
            ("v 0 0 0 0\n", 1, "weight"),
            ("v 1e30 0 0 1e-20\n", 1, "not finite"),
            (&format!("{QUAD}f 1 2 5\n"), 5, "out of range"),
            (&format!("{QUAD}f 1 2 0\n"), 5, "index 0"),
            (&format!("{QUAD}f 1 2 -5\n"), 5, "out of range"),
            (&format!("{QUAD}f 1 2\n"), 5, "at least 3"),
            (
                &format!("{QUAD}f 1/1 2 3\n"),
                5,
                "texture coordinate index 1 is out of range",
            ),
            (&format!("{QUAD}f 1//9 2 3\n"), 5, "normal index 9"),
            (&format!("{QUAD}f 1/2/3/4 2 3\n"), 5, "three parts"),
            (&format!("{QUAD}f /1 2 3\n"), 5, "no vertex index"),
            (&format!("{QUAD}f 1 2 99999999999999999999999\n"), 5, "not an integer"),
            (&format!("{QUAD}usemtl\n"), 5, "usemtl"),
            (&format!("f 1 2 3\n{QUAD}"), 1, "out of range"),
        ];
        for (text, line, needle) in cases {
            let (l, msg) = error(text);
            assert_eq!(l, Some(line), "{text:?}: {msg}");
            assert!(msg.contains(needle), "{text:?}: {msg}");
        }
        let (l, msg) = error("# nothing here\nv 0 0 0\n");
        assert_eq!(l, None);
        assert!(msg.contains("no triangles"));
        let (_, msg) = error(&format!("{QUAD}l 1 2\n"));
        assert!(msg.contains("no triangles"), "lines alone are not a mesh: {msg}");
        let (l, _) = error("v 0 0 0\n\u{0}\u{ff}\n");
        assert_eq!(
            l, None,
            "a NUL-ish line without keyword is ignored, but then there are no triangles"
        );
        let bad_utf8 = b"v 0 0 0\nv \xff 0 0\n";
        match load_obj_bytes(bad_utf8, Path::new("x.obj")) {
            Err(RenderError::Model {
                line: Some(2), message, ..
            }) => assert!(message.contains("UTF-8")),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn error_messages_show_file_and_line() {
        let e = load("v 0 0 nan\n").unwrap_err().to_string();
        assert!(e.starts_with("test.obj:1:"), "{e}");
    }

    #[test]
    fn mixed_vertex_colours_are_rejected() {
        let (_, msg) = error("v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        assert!(msg.contains("colours"), "{msg}");
        assert!(load("v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nf 1 2 3\n").is_ok());
    }

    #[test]
    fn degenerate_triangles_load_and_count() {
        let m = load("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\nf 4 4 4\n").unwrap();
        assert_eq!(m.triangle_count(), 3);
        assert_eq!(m.meshes[0].degenerate_triangles(), 2);
        for n in &m.meshes[0].normals {
            assert!(n.iter().all(|c| c.is_finite()));
        }
    }

    #[test]
    fn mtllib_is_ignored_and_never_opened() {
        let m = load(&format!("mtllib ../../etc/passwd\n{QUAD}usemtl x\nf 1 2 3\n")).unwrap();
        assert_eq!(m.triangle_count(), 1);
    }
}
