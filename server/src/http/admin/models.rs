//! Models of one's own in the dashboard: the list (with triangles, meshes, what the
//! loader set aside, a thumbnail and the studies using each), the upload, streamed to a
//! temporary file on its own route, and deleting a model no study uses.

use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::extract::{Multipart, Path, Query, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html, see_other};
use crate::http::{ApiError, AppState};
use crate::models::{MAX_MODEL_BYTES, MAX_MODEL_MESHES, MAX_MODEL_TRIANGLES, MAX_MODEL_VERTICES, UploadError};
use crate::store::{Experimenter, UploadedModel};

struct ModelView {
    model: UploadedModel,
    size: String,
    ignored: Vec<String>,
    can_delete: bool,
    just_added: bool,
}

#[derive(Template)]
#[template(path = "admin/models.html")]
struct ModelsPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    models: Vec<ModelView>,
    max_mib: u64,
    max_vertices: usize,
    max_triangles: usize,
    max_meshes: usize,
}

#[derive(Deserialize)]
pub struct PageQuery {
    added: Option<i64>,
}

fn ignored_lines(json: &str) -> Vec<String> {
    #[derive(Deserialize)]
    struct One {
        what: String,
        count: usize,
        first_line: usize,
    }
    serde_json::from_str::<Vec<One>>(json)
        .unwrap_or_default()
        .into_iter()
        .map(|i| format!("ignored {} {}, first at line {}", i.count, i.what, i.first_line))
        .collect()
}

/// `GET /admin/models`: the uploaded models one may use, and the upload form.
pub async fn page(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(q): Query<PageQuery>,
) -> PageResult {
    let me = &a.session.experimenter;
    let models = state
        .store
        .visible_models(me)
        .await?
        .into_iter()
        .map(|m| ModelView {
            size: format!("{:.1} MiB", m.bytes as f64 / (1 << 20) as f64),
            ignored: ignored_lines(&m.ignored),
            can_delete: m.used_by.is_empty() && (me.is_admin || m.owner_id == Some(me.id)),
            just_added: q.added == Some(m.id),
            model: m,
        })
        .collect();
    html(ModelsPage {
        me,
        csrf: &a.session.csrf_token,
        models,
        max_mib: MAX_MODEL_BYTES >> 20,
        max_vertices: MAX_MODEL_VERTICES,
        max_triangles: MAX_MODEL_TRIANGLES,
        max_meshes: MAX_MODEL_MESHES,
    })
}

fn refused(e: UploadError) -> HtmlError {
    HtmlError(match e {
        UploadError::Refused(m) => ApiError::Invalid(m),
        e @ UploadError::TooLarge => ApiError::TooLarge(e.to_string()),
        UploadError::Store(s) => s.into(),
        UploadError::Io(m) => ApiError::Internal(m),
    })
}

fn wants_json(headers: &HeaderMap) -> bool {
    headers
        .get(header::ACCEPT)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.contains("application/json"))
}

/// `POST /admin/models` (multipart: `csrf` first, then `name`, `replace` and the
/// `model` file): the file is read as it arrives, refused past 64 MiB, checked by the
/// loader within the limits, and only then stored under its hash and recorded. A
/// browser's form gets 303 to the list, which shows what was set aside; a client that
/// accepts JSON gets 201 with the same. A name in use: 409 unless `replace`.
pub async fn upload(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    headers: HeaderMap,
    mut form: Multipart,
) -> Result<Response, HtmlError> {
    let bad = |m: String| HtmlError(ApiError::Invalid(m));
    let mut csrf_ok = headers
        .get("x-csrf-token")
        .and_then(|v| v.to_str().ok())
        .is_some_and(|t| crate::auth::constant_time_eq(t, &a.session.csrf_token));
    let (mut name, mut replace, mut file_name) = (String::new(), false, String::new());
    let mut bytes: Option<Vec<u8>> = None;
    loop {
        let field = match form.next_field().await {
            Ok(Some(f)) => f,
            Ok(None) => break,
            Err(e) => return Err(body_error(e.body_text(), e.status())),
        };
        let field_name = field.name().unwrap_or("").to_string();
        if field_name == "csrf" {
            let t = field.text().await.map_err(|e| body_error(e.body_text(), e.status()))?;
            csrf_ok = crate::auth::constant_time_eq(&t, &a.session.csrf_token);
            continue;
        }
        // Nothing of the file is read before the form's token is known to be good.
        if !csrf_ok {
            return Err(HtmlError(ApiError::Forbidden(
                "the form's security token is missing or stale; reload the page and try again".into(),
            )));
        }
        match field_name.as_str() {
            "name" => name = field.text().await.map_err(|e| body_error(e.body_text(), e.status()))?,
            "replace" => replace = field.text().await.is_ok_and(|v| v == "1" || v == "on" || v == "true"),
            "model" => {
                file_name = field.file_name().unwrap_or("").to_string();
                // To a temporary file as it arrives: a slow upload holds disk, not
                // memory, and the file is gone whatever ends the request.
                let mut part = Incoming::create(state.models.root()).await.map_err(refused)?;
                let mut field = field;
                let mut written: u64 = 0;
                loop {
                    match field.chunk().await {
                        Ok(Some(chunk)) => {
                            written += chunk.len() as u64;
                            if written > MAX_MODEL_BYTES {
                                return Err(refused(UploadError::TooLarge));
                            }
                            part.write(&chunk).await.map_err(refused)?;
                        }
                        Ok(None) => break,
                        Err(e) => return Err(body_error(e.body_text(), e.status())),
                    }
                }
                bytes = Some(part.finish().await.map_err(refused)?);
            }
            _ => {}
        }
    }
    if !csrf_ok {
        return Err(HtmlError(ApiError::Forbidden(
            "the form's security token is missing or stale; reload the page and try again".into(),
        )));
    }
    let bytes = bytes.ok_or_else(|| bad("choose an OBJ file".into()))?;
    let name = match name.trim() {
        "" => crate::models::name_from_file(&file_name),
        n => n.to_string(),
    };
    let me = &a.session.experimenter;
    let (id, inspected) =
        crate::models::add_model(&state.store, state.models.root(), Some(me.id), &name, bytes, replace)
            .await
            .map_err(refused)?;
    tracing::info!(experimenter = me.id, model = %name, triangles = inspected.triangles, "model uploaded");
    if wants_json(&headers) {
        let mut r = (
            StatusCode::CREATED,
            axum::Json(serde_json::json!({
                "id": id,
                "name": name,
                "file": crate::store::upload_file(&inspected.blake3),
                "reference": format!("{}{name}", diaphane_generator::UPLOAD_PREFIX),
                "blake3": inspected.blake3,
                "vertices": inspected.vertices,
                "triangles": inspected.triangles,
                "meshes": inspected.meshes,
                "ignored": inspected.ignored_lines(),
            })),
        )
            .into_response();
        r.headers_mut()
            .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
        return Ok(r);
    }
    Ok(see_other(&format!("/admin/models?added={id}")))
}

/// An upload's temporary file, `models/uploads/.incoming/<random>.part` under the model
/// root (the same file system as where it is stored): removed when dropped.
struct Incoming {
    path: std::path::PathBuf,
    file: tokio::fs::File,
}

impl Incoming {
    async fn create(root: &std::path::Path) -> Result<Incoming, UploadError> {
        let dir = root.join("models/uploads/.incoming");
        tokio::fs::create_dir_all(&dir)
            .await
            .map_err(|e| UploadError::Io(format!("{}: {e}", dir.display())))?;
        let path = dir.join(format!("{}.part", crate::store::random_token()));
        let file = tokio::fs::File::create(&path)
            .await
            .map_err(|e| UploadError::Io(format!("{}: {e}", path.display())))?;
        Ok(Incoming { path, file })
    }

    async fn write(&mut self, chunk: &[u8]) -> Result<(), UploadError> {
        use tokio::io::AsyncWriteExt;
        self.file
            .write_all(chunk)
            .await
            .map_err(|e| UploadError::Io(format!("{}: {e}", self.path.display())))
    }

    /// The whole file, read back once it has all arrived (the loader reads bytes).
    async fn finish(mut self) -> Result<Vec<u8>, UploadError> {
        use tokio::io::AsyncWriteExt;
        self.file.flush().await.map_err(|e| UploadError::Io(e.to_string()))?;
        tokio::fs::read(&self.path)
            .await
            .map_err(|e| UploadError::Io(format!("{}: {e}", self.path.display())))
    }
}

impl Drop for Incoming {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// A multipart body that could not be read: too large (413), or broken (400).
fn body_error(text: String, status: StatusCode) -> HtmlError {
    HtmlError(if status == StatusCode::PAYLOAD_TOO_LARGE {
        ApiError::TooLarge(format!("the file is larger than {} MiB", MAX_MODEL_BYTES >> 20))
    } else {
        ApiError::BadRequest(text)
    })
}

fn model_id(id: &str) -> Result<i64, HtmlError> {
    id.parse()
        .map_err(|_| HtmlError(ApiError::NotFound("no such model".into())))
}

/// `POST /admin/models/{id}/delete`: its owner or an administrator, while no study
/// uses it (409 otherwise). The file goes once no record holds it.
pub async fn delete(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
) -> PageResult {
    let (hash, still_held) = state
        .store
        .delete_model(&a.session.experimenter, model_id(&id)?)
        .await?;
    if !still_held {
        let path = state.models.root().join(crate::store::upload_file(&hash));
        if let Err(e) = tokio::fs::remove_file(&path).await {
            tracing::warn!(path = %path.display(), "a deleted model's file stays: {e}");
        }
    }
    Ok(see_other("/admin/models"))
}

/// `GET /admin/models/{id}/thumbnail.png`: the model in the classic preset, as the
/// studio first shows a model.
pub async fn thumbnail(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
) -> Result<Response, HtmlError> {
    let m = state
        .store
        .visible_model(&a.session.experimenter, model_id(&id)?)
        .await?;
    let spec = diaphane_renderer::SceneSpec::from_json(
        &serde_json::json!({"model": m.file(), "size": [192, 192], "method": "classic",
                            "camera": {"yaw_deg": 30, "pitch_deg": 15}})
        .to_string(),
    )
    .map_err(|e| HtmlError(ApiError::Internal(e.to_string())))?;
    super::studies::png_of(&state, spec, &m.name).await
}
