//! Models of one's own, as files: the limits of an upload, reading it (strict about
//! what the renderer uses, lenient about the rest: [`diaphane_renderer::geometry::obj`]),
//! and storing it content-addressed under the model root. Shared by the dashboard's
//! upload route and `diaphane models add`; the records are [`crate::store`]'s.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use diaphane_renderer::geometry::{Ignored, ObjLimits, load_obj_bytes_within};

use crate::store::{NewModel, Store, StoreError, upload_file};

/// Largest OBJ file an upload takes, streamed to a temporary file as it arrives.
pub const MAX_MODEL_BYTES: u64 = 64 << 20;
/// Most vertices, triangles and meshes of an uploaded model.
pub const MAX_MODEL_VERTICES: usize = 5_000_000;
pub const MAX_MODEL_TRIANGLES: usize = 10_000_000;
pub const MAX_MODEL_MESHES: usize = 256;
/// Longest an upload's parsing may take.
pub const MODEL_PARSE_TIMEOUT: Duration = Duration::from_secs(60);

/// What reading an uploaded file found.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Inspected {
    pub blake3: String,
    pub bytes: u64,
    pub vertices: usize,
    pub triangles: usize,
    pub meshes: usize,
    /// What was set aside as unused, each with the line of its first case.
    pub ignored: Vec<Ignored>,
}

impl Inspected {
    /// The leniencies as people read them: "ignored 12 texture references, first at
    /// line 50".
    pub fn ignored_lines(&self) -> Vec<String> {
        self.ignored.iter().map(Ignored::to_string).collect()
    }
}

/// Why an upload was refused (a client's mistake: 4xx, nothing written).
#[derive(Debug, thiserror::Error)]
pub enum UploadError {
    #[error("{0}")]
    Refused(String),
    #[error("the file is larger than {} MiB", MAX_MODEL_BYTES >> 20)]
    TooLarge,
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error("storing the model: {0}")]
    Io(String),
}

/// Reads an OBJ file's bytes within the upload limits. `name` is only for messages.
pub fn inspect(bytes: &[u8], name: &str) -> Result<Inspected, UploadError> {
    let refuse = |m: String| Err(UploadError::Refused(m));
    if bytes.len() as u64 > MAX_MODEL_BYTES {
        return Err(UploadError::TooLarge);
    }
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return refuse("the file is empty: an OBJ file has `v` and `f` lines".into());
    }
    if bytes.starts_with(b"PK\x03\x04") || bytes.starts_with(b"\x1f\x8b") {
        return refuse("the file is an archive (zip or gzip): upload the OBJ file inside it".into());
    }
    if bytes[..bytes.len().min(8192)].contains(&0) {
        return refuse("the file holds binary data: an OBJ file is text".into());
    }
    let limits = ObjLimits {
        vertices: MAX_MODEL_VERTICES,
        triangles: MAX_MODEL_TRIANGLES,
        meshes: MAX_MODEL_MESHES,
        deadline: Some(Instant::now() + MODEL_PARSE_TIMEOUT),
    };
    let model =
        load_obj_bytes_within(bytes, Path::new(name), &limits).map_err(|e| UploadError::Refused(e.to_string()))?;
    Ok(Inspected {
        blake3: model.content_hash.clone(),
        bytes: bytes.len() as u64,
        vertices: model.meshes.iter().map(|m| m.positions.len()).sum(),
        triangles: model.triangle_count(),
        meshes: model.meshes.len(),
        ignored: model.ignored.clone(),
    })
}

/// A name for an upload from its file's name, when none is given: lower-cased, what is
/// not `[a-z0-9_-]` made a dash, at most 40 characters. (The name is metadata; the
/// file is stored under its hash.)
pub fn name_from_file(file_name: &str) -> String {
    let stem = Path::new(file_name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut out: String = stem
        .to_lowercase()
        .chars()
        .map(|c| {
            if c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_' || c == '-' {
                c
            } else {
                '-'
            }
        })
        .collect();
    out.truncate(crate::store::MAX_MODEL_NAME);
    let out = out.trim_matches('-').to_string();
    if out.is_empty() { "model".into() } else { out }
}

/// Reads, checks and stores an upload: the file is written under the model root only
/// once it has passed every check, then recorded under `owner` as `name`.
pub async fn add_model(
    store: &Store,
    model_root: &Path,
    owner: Option<i64>,
    name: &str,
    bytes: Vec<u8>,
    replace: bool,
) -> Result<(i64, Inspected), UploadError> {
    crate::store::check_model_name(name)?;
    let label = name.to_string();
    let (bytes, inspected) = tokio::task::spawn_blocking(move || inspect(&bytes, &label).map(|i| (bytes, i)))
        .await
        .map_err(|e| UploadError::Io(e.to_string()))??;
    let path: PathBuf = model_root.join(upload_file(&inspected.blake3));
    if !path.exists() {
        let dir = path.parent().expect("an upload's file has a folder").to_path_buf();
        tokio::task::spawn_blocking(move || {
            std::fs::create_dir_all(&dir).map_err(|e| UploadError::Io(format!("{}: {e}", dir.display())))?;
            diaphane_renderer::files::write_atomically(&path, &bytes).map_err(|e| UploadError::Io(e.to_string()))
        })
        .await
        .map_err(|e| UploadError::Io(e.to_string()))??;
    }
    let ignored = serde_json::to_string(&inspected.ignored).expect("leniencies serialise");
    let id = store
        .add_model(
            owner,
            &NewModel {
                name,
                blake3: &inspected.blake3,
                bytes: inspected.bytes as i64,
                vertices: inspected.vertices as i64,
                triangles: inspected.triangles as i64,
                meshes: inspected.meshes as i64,
                ignored: &ignored,
            },
            replace,
        )
        .await?;
    Ok((id, inspected))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn refused(bytes: &[u8]) -> String {
        match inspect(bytes, "t.obj") {
            Err(UploadError::Refused(m)) => m,
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn hostile_files_are_refused_with_a_reason() {
        assert!(refused(b"").contains("empty"));
        assert!(refused(b"  \n\r\n").contains("empty"));
        assert!(refused(b"PK\x03\x04rest").contains("archive"));
        assert!(refused(b"\x1f\x8b\x08").contains("archive"));
        assert!(refused(b"v 0 0 0\n\x00\x01\x02").contains("binary"));
        assert!(refused(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n").contains(":4"));
        assert!(refused(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -4\n").contains(":4"));
        assert!(refused(b"v 0 0 NaN\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").contains(":1"));
        assert!(refused(b"v 0 0 1e300\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").contains(":1"));
        assert!(refused(b"v 0 0 0\nv 1 0 0\n").contains("no triangles"));
        assert!(refused(b"v 0 0 0\nv 1 0 0\nf 1 2\n").contains("no triangles"));
        // A face of thousands of vertices is counted as the triangles it makes.
        let mut big = String::new();
        for i in 0..5000 {
            big.push_str(&format!("v {} {} 0\n", (i as f64).cos(), (i as f64).sin()));
        }
        big.push('f');
        for i in 1..=5000 {
            big.push_str(&format!(" {i}"));
        }
        big.push('\n');
        assert_eq!(inspect(big.as_bytes(), "t.obj").unwrap().triangles, 4998);
    }

    #[test]
    fn a_file_beyond_the_counts_is_refused_where_it_goes_beyond() {
        let mut text = String::from("v 0 0 0\nv 1 0 0\nv 0 1 0\n");
        // MAX_MODEL_TRIANGLES + 1 triangles in faces of 1000 vertices would be 10 MB of
        // text; the count is checked as the lines are read.
        let face: String = std::iter::once("f".to_string())
            .chain((0..1002).map(|k| format!(" {}", 1 + k % 3)))
            .collect::<String>()
            + "\n";
        for _ in 0..(MAX_MODEL_TRIANGLES / 1000 + 1) {
            text.push_str(&face);
        }
        let m = refused(text.as_bytes());
        assert!(m.contains(&format!("more than {MAX_MODEL_TRIANGLES} triangles")), "{m}");
    }

    #[test]
    fn crlf_files_load_and_leniencies_are_counted() {
        let text = b"v 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\nusemtl\r\nf 1/5 2/6 3/7\r\nf 1 2\r\n";
        let i = inspect(text, "t.obj").unwrap();
        assert_eq!((i.vertices, i.triangles, i.meshes), (3, 1, 1));
        let lines = i.ignored_lines();
        assert!(
            lines.iter().any(|l| l.contains("texture") && l.contains("line 5")),
            "{lines:?}"
        );
        assert!(
            lines
                .iter()
                .any(|l| l.contains("fewer than three") && l.contains("line 6")),
            "{lines:?}"
        );
    }

    #[test]
    fn names_from_files_never_carry_a_path() {
        assert_eq!(name_from_file("Bunny Scan.OBJ"), "bunny-scan");
        assert_eq!(name_from_file("../../etc/passwd"), "passwd");
        assert_eq!(name_from_file("...."), "model");
        assert!(name_from_file(&"x".repeat(100)).len() <= 40);
        assert!(crate::store::check_model_name(&name_from_file("Ünïcode ☃.obj")).is_ok());
    }
}
