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

/// Bounds on what loading one file may cost, beyond the loader's own
/// ([`MAX_TRIANGLES`]): what a server applies to a model someone uploads.
#[derive(Clone, Debug)]
pub struct ObjLimits {
    pub vertices: usize,
    pub triangles: usize,
    pub meshes: usize,
    /// Reading stops with an error once this instant has passed.
    pub deadline: Option<std::time::Instant>,
}

impl Default for ObjLimits {
    fn default() -> Self {
        ObjLimits {
            vertices: usize::MAX,
            triangles: MAX_TRIANGLES,
            meshes: usize::MAX,
            deadline: None,
        }
    }
}

/// Loads OBJ text already in memory; `file` is used in error messages.
pub fn load_obj_bytes(bytes: &[u8], file: &Path) -> Result<Model> {
    load_obj_bytes_within(bytes, file, &ObjLimits::default())
}

/// [`load_obj_bytes`] within `limits`: a file beyond them is refused with the line
/// where it went beyond (the vertex or triangle count as it is read, so a huge file is
/// refused without being parsed whole), or for its meshes once they are known.
pub fn load_obj_bytes_within(bytes: &[u8], file: &Path, limits: &ObjLimits) -> Result<Model> {
    let summary = check(bytes, file, limits)?;
    let cleaned = (!summary.ignored.is_empty()).then(|| set_aside(bytes, &summary));
    let text = cleaned.as_deref().unwrap_or(bytes);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ignore_points: true,
        ignore_lines: true,
    };
    // Materials are not used (colours come from the scene spec); never open MTL files.
    let (models, _) = tobj::load_obj_buf(&mut Cursor::new(text), &options, |_| Ok(Default::default()))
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
    if meshes.len() > limits.meshes {
        return Err(model_err(
            file,
            None,
            format!(
                "{} meshes (objects or groups); the limit is {}",
                meshes.len(),
                limits.meshes
            ),
        ));
    }
    if meshes.is_empty() {
        let set_aside: Vec<String> = summary.ignored.iter().map(Ignored::to_string).collect();
        return Err(model_err(
            file,
            None,
            if set_aside.is_empty() {
                "no triangles (the file has no faces with three or more vertices)".to_string()
            } else {
                format!(
                    "no triangles (the file has no faces with three or more vertices; {})",
                    set_aside.join("; ")
                )
            },
        ));
    }
    Ok(Model {
        source: file.display().to_string(),
        origin,
        meshes,
        // The file's own bytes: what was set aside is the same for the same file.
        content_hash: blake3::hash(bytes).to_hex().to_string(),
        ignored: summary.ignored,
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
    /// What the file holds that the renderer does not use and was set aside.
    ignored: Vec<Ignored>,
    /// The file's texture or normal references are dropped before tobj reads it (some
    /// resolve to nothing); vertex colours are dropped too (they are never used).
    drop_texture_refs: bool,
    drop_normal_refs: bool,
    /// Lines tobj must not see (empty `usemtl`, faces of fewer than three vertices).
    skipped_lines: Vec<usize>,
    strip_colours: bool,
}

/// Data the renderer never uses, set aside while loading instead of refusing the file
/// (each kind counted, with the line of its first case): "ignored 12 texture
/// references, first at line 50".
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Ignored {
    pub what: &'static str,
    pub count: usize,
    pub first_line: usize,
}

impl std::fmt::Display for Ignored {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "ignored {} {}, first at line {}",
            self.count, self.what, self.first_line
        )
    }
}

/// Kinds of [`Ignored`].
const DANGLING_TEXTURE: &str = "texture references to texture coordinates the file does not define";
const DANGLING_NORMAL: &str = "normal references to normals the file does not define (normals computed instead)";
const BAD_COLOUR: &str = "vertex colours that are not finite numbers or not on every vertex (colours are not used)";
const EMPTY_USEMTL: &str = "`usemtl` lines without a material name (materials are not used)";
const SHORT_FACE: &str = "faces with fewer than three vertices";

fn note(ignored: &mut Vec<Ignored>, what: &'static str, line: usize) {
    match ignored.iter_mut().find(|i| i.what == what) {
        Some(i) => i.count += 1,
        None => ignored.push(Ignored {
            what,
            count: 1,
            first_line: line,
        }),
    }
}

/// Validates the file line by line, with the same rules tobj applies plus the checks
/// it lacks. Indices must refer to elements defined on earlier lines, as the OBJ
/// format specifies.
fn check(bytes: &[u8], file: &Path, limits: &ObjLimits) -> Result<Summary> {
    let mut counts = Counts::default();
    let mut coloured_vertices = 0usize;
    let mut first_coloured = 0usize;
    let mut triangles = 0usize;
    let mut has_names = false;
    let mut ignored: Vec<Ignored> = Vec::new();
    let mut skipped_lines: Vec<usize> = Vec::new();
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        let line_no = i + 1;
        let err = |msg: String| model_err(file, Some(line_no), msg);
        if i % 65_536 == 0
            && let Some(deadline) = limits.deadline
            && std::time::Instant::now() > deadline
        {
            return Err(err("reading the file took too long".into()));
        }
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
                // Positions (and a weight) must be numbers; colours are not used, so a
                // colour that is not one is set aside, not refused.
                let positions = if n == 6 { &args[..3] } else { &args[..] };
                let values = numbers(positions, &err)?;
                if n == 6 && numbers(&args[3..], &err).is_err() {
                    note(&mut ignored, BAD_COLOUR, line_no);
                }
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
                    if coloured_vertices == 0 {
                        first_coloured = line_no;
                    }
                    coloured_vertices += 1;
                }
                counts.v += 1;
                if counts.v > limits.vertices {
                    return Err(err(format!("more than {} vertices", limits.vertices)));
                }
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
                    if keyword == "f" && !args.is_empty() {
                        // A stray point or edge among triangles makes no surface.
                        note(&mut ignored, SHORT_FACE, line_no);
                        skipped_lines.push(line_no);
                        continue;
                    }
                    return Err(err(format!(
                        "`{keyword}` needs at least {min} vertices, got {}",
                        args.len()
                    )));
                }
                for a in &args {
                    match check_reference(a, &counts) {
                        Ok(()) => {}
                        // Texture coordinates are never used, and normals that are not
                        // there are computed: only the vertex index must resolve.
                        Err(BadReference::OutOfRange {
                            what: "texture coordinate",
                            ..
                        }) => note(&mut ignored, DANGLING_TEXTURE, line_no),
                        Err(BadReference::OutOfRange { what: "normal", .. }) => {
                            note(&mut ignored, DANGLING_NORMAL, line_no)
                        }
                        Err(m) => return Err(err(format!("vertex reference `{a}`: {m}"))),
                    }
                }
                if keyword == "f" {
                    triangles += args.len() - 2;
                    let most = limits.triangles.min(MAX_TRIANGLES);
                    if triangles > most {
                        return Err(err(format!("more than {most} triangles")));
                    }
                }
            }
            "usemtl" if args.is_empty() => {
                note(&mut ignored, EMPTY_USEMTL, line_no);
                skipped_lines.push(line_no);
            }
            "o" | "g" => has_names = true,
            _ => {}
        }
    }
    if coloured_vertices != 0 && coloured_vertices != counts.v {
        // Colours on some vertices only: tobj would misalign them; they are not used.
        note(&mut ignored, BAD_COLOUR, first_coloured);
    }
    let has = |what| ignored.iter().any(|i: &Ignored| i.what == what);
    Ok(Summary {
        has_names,
        drop_texture_refs: has(DANGLING_TEXTURE),
        drop_normal_refs: has(DANGLING_NORMAL),
        strip_colours: has(BAD_COLOUR),
        skipped_lines,
        ignored,
    })
}

/// The file as tobj is to read it: what [`check`] set aside taken out (where some
/// texture or normal references dangle, every such reference and the `vt` or `vn`
/// lines; colours from every vertex; the skipped lines emptied), every line kept in its
/// place.
fn set_aside(bytes: &[u8], summary: &Summary) -> Vec<u8> {
    let mut out = Vec::with_capacity(bytes.len());
    let mut skipped = summary.skipped_lines.iter().peekable();
    for (i, raw) in bytes.split(|&b| b == b'\n').enumerate() {
        if i > 0 {
            out.push(b'\n');
        }
        if skipped.peek() == Some(&&(i + 1)) {
            skipped.next();
            continue;
        }
        // `check` passed: every line is UTF-8.
        let line = std::str::from_utf8(raw).unwrap_or("");
        let mut words = line.split_whitespace();
        match words.next() {
            Some("f") if summary.drop_texture_refs || summary.drop_normal_refs => {
                out.extend_from_slice(b"f");
                for r in words {
                    let mut parts = r.split('/');
                    let v = parts.next().unwrap_or("");
                    let vt = parts.next().filter(|_| !summary.drop_texture_refs).unwrap_or("");
                    let vn = parts.next().filter(|_| !summary.drop_normal_refs).unwrap_or("");
                    let r = match (vt.is_empty(), vn.is_empty()) {
                        (true, true) => v.to_string(),
                        (false, true) => format!("{v}/{vt}"),
                        (true, false) => format!("{v}//{vn}"),
                        (false, false) => format!("{v}/{vt}/{vn}"),
                    };
                    out.push(b' ');
                    out.extend_from_slice(r.as_bytes());
                }
            }
            // tobj pairs normals with vertex indices where faces name none: the
            // normals go too, so that they are computed, as for a file without them.
            Some("vn") if summary.drop_normal_refs => {}
            Some("vt") if summary.drop_texture_refs => {}
            Some("v") if summary.strip_colours => {
                let args: Vec<&str> = words.collect();
                let keep = if args.len() == 6 { 3 } else { args.len() };
                out.extend_from_slice(format!("v {}", args[..keep].join(" ")).as_bytes());
            }
            _ => out.extend_from_slice(raw),
        }
    }
    out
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
            (&format!("{QUAD}f 1/2/3/4 2 3\n"), 5, "three parts"),
            (&format!("{QUAD}f /1 2 3\n"), 5, "no vertex index"),
            (&format!("{QUAD}f 1 2 99999999999999999999999\n"), 5, "not an integer"),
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

    /// The five refusals of files from the wild (Blender, Rhino, Wings 3D…), all for
    /// data the renderer never uses: now each is set aside, counted with its first
    /// line, and the surface loads as it would without it.
    #[test]
    fn what_the_renderer_does_not_use_is_set_aside_and_counted() {
        let plain = load(&format!("{QUAD}f 1 2 3\nf 1 3 4\n")).unwrap();
        let cases: [(&str, &str, usize, usize); 6] = [
            ("vt 0 0\nf 1/1 2/2 3/3\nf 1/1 3/9 4/1\n", DANGLING_TEXTURE, 3, 6),
            ("vn 0 0 1\nf 1//1 2//1 3//1\nf 1//1 3//7 4//7\n", DANGLING_NORMAL, 2, 7),
            ("f 1 2 3\nf 1 3\nf 1 3 4\nf 2\n", SHORT_FACE, 2, 6),
            ("usemtl\nf 1 2 3\nusemtl \nf 1 3 4\n", EMPTY_USEMTL, 2, 5),
            ("", "", 0, 0),
            ("", "", 0, 0),
        ];
        for (tail, what, count, first) in cases.into_iter().filter(|c| !c.0.is_empty()) {
            let m = load(&format!("{QUAD}{tail}")).unwrap();
            assert_eq!(
                m.ignored,
                vec![Ignored {
                    what,
                    count,
                    first_line: first
                }],
                "{tail:?}"
            );
            assert_eq!(m.triangle_count(), 2, "{tail:?}");
            assert_eq!(m.meshes[0].positions, plain.meshes[0].positions, "{tail:?}");
            assert!(
                !m.meshes[0].normals_from_file || what != DANGLING_NORMAL,
                "normals computed"
            );
            assert!(
                m.ignored[0].to_string().starts_with(&format!("ignored {count} ")),
                "{}",
                m.ignored[0]
            );
        }
        // NaN in a colour, and colours on some vertices only.
        for text in [
            "v 0 0 0 nan 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nf 1 2 3\n",
            "v 0 0 0 1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
        ] {
            let m = load(text).unwrap();
            assert_eq!(m.ignored.len(), 1, "{text:?}");
            assert_eq!(
                (m.ignored[0].what, m.ignored[0].first_line),
                (BAD_COLOUR, 1),
                "{text:?}"
            );
            assert_eq!(m.triangle_count(), 1);
        }
        // Colours on every vertex are no problem at all; a NaN position still is.
        assert!(
            load("v 0 0 0 1 0 0\nv 1 0 0 1 0 0\nv 0 1 0 1 0 0\nf 1 2 3\n")
                .unwrap()
                .ignored
                .is_empty()
        );
        assert_eq!(error("v 0 0 nan 1 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").0, Some(1));
        // The file's hash is its own bytes, whatever was set aside.
        let text = format!("{QUAD}usemtl\nf 1 2 3\n");
        assert_eq!(
            load(&text).unwrap().content_hash,
            blake3::hash(text.as_bytes()).to_hex().to_string()
        );
        // Left with no triangles: still refused, saying what was set aside.
        let (_, msg) = error(&format!("{QUAD}f 1 2\n"));
        assert!(
            msg.contains("no triangles")
                && msg.contains("ignored 1 faces with fewer than three vertices, first at line 5"),
            "{msg}"
        );
        // A vertex index that does not resolve is still an error: it is the surface.
        assert_eq!(error(&format!("{QUAD}f 1/9 2 5\n")).0, Some(5));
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
