//! The studio (`/admin/studio`): the thesis's application for combining visual cues
//! (sec. 2.5, fig. 2.11), in the dashboard. The page edits a scene spec and asks for
//! frames; each frame is drawn by the render worker through the stimulus's own path
//! (`RenderWorker::frame`, byte-identical to the stimulus of the same spec), in the
//! worker's studio lane, so a participant's stimulus never waits behind one. A design
//! is kept as a method of one's own (`saved_methods`).

use std::collections::HashSet;
use std::sync::{Arc, Mutex, PoisonError};
use std::time::{Duration, Instant};

use askama::Template;
use axum::Extension;
use axum::extract::{Path, State};
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use diaphane_renderer::spec::Method;
use diaphane_renderer::{RenderError, SceneSpec};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html};
use crate::http::{ApiError, AppState};
use crate::store::{Experimenter, SavedMethod};
use crate::worker::FrameEncoding;

/// The largest frame asked for while dragging or sliding (pixels): bounds what one
/// studio job costs, and so what a participant's stimulus queued behind it waits.
pub const MAX_FRAME_PIXELS: u64 = 1024 * 1024;
/// The largest view the studio measures at every layer budget (pixels): the
/// measurement renders each budget up to the scene's depth complexity and the exact
/// stack, so it is the costliest studio job; this bounds it (and, with one measurement at
/// a time server-wide, what a participant's stimulus can wait behind it).
pub const MAX_MEASURE_PIXELS: u64 = 512 * 512;
/// The largest view the studio exports as a 2.5D zip (pixels): every layer is written
/// and zipped in memory, so this bounds the job and the answer (a larger one:
/// `diaphane render`).
pub const MAX_EXPORT_PIXELS: u64 = 1024 * 1024;

/// The shortest time between two frames of one session: at most 30 frames a second.
pub const MIN_FRAME_INTERVAL: Duration = Duration::from_millis(33);

/// Studio sessions with a frame in flight, and when each last asked for one.
#[derive(Default)]
pub struct StudioSessions {
    in_flight: Mutex<HashSet<String>>,
    last: Mutex<std::collections::HashMap<String, Instant>>,
}

/// Frees a session's slot when its frame is answered (or its request dropped).
struct InFlight<'a> {
    sessions: &'a StudioSessions,
    key: String,
}

impl Drop for InFlight<'_> {
    fn drop(&mut self) {
        self.sessions
            .in_flight
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .remove(&self.key);
    }
}

impl StudioSessions {
    /// A slot for one frame of `key`'s session, or how long to wait (seconds) when it
    /// has one in flight or asked too lately.
    fn take(&self, key: &str) -> Result<InFlight<'_>, u32> {
        let now = Instant::now();
        {
            let mut last = self.last.lock().unwrap_or_else(PoisonError::into_inner);
            if last.len() > 10_000 {
                last.retain(|_, t| now.duration_since(*t) < Duration::from_secs(60));
            }
            if let Some(t) = last.get(key)
                && now.duration_since(*t) < MIN_FRAME_INTERVAL
            {
                return Err(1);
            }
            let mut in_flight = self.in_flight.lock().unwrap_or_else(PoisonError::into_inner);
            if !in_flight.insert(key.to_string()) {
                return Err(1);
            }
            last.insert(key.to_string(), now);
        }
        Ok(InFlight {
            sessions: self,
            key: key.to_string(),
        })
    }
}

#[derive(Template)]
#[template(path = "admin/studio.html")]
struct StudioPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    /// (file, label): the server's models, then uploads one may use.
    models: Vec<(String, String)>,
    model_files: Vec<String>,
    presets: Vec<&'static str>,
    saved: Vec<SavedMethod>,
    /// The studies each saved method is shared with.
    shares: Vec<crate::store::MethodShare>,
    /// Methods others shared with a study one is on.
    shared: Vec<crate::store::SharedMethod>,
    /// The studies one may share with (slug, title).
    studies: Vec<(String, String)>,
}

impl StudioPage<'_> {
    fn shares_of(&self, id: &i64) -> Vec<&crate::store::MethodShare> {
        self.shares.iter().filter(|s| s.method_id == *id).collect()
    }
}

/// `GET /admin/studio`.
pub async fn page(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let me = &a.session.experimenter;
    let models = studio_models(&state, &a).await?;
    html(StudioPage {
        me,
        csrf: &a.session.csrf_token,
        model_files: models.iter().map(|(f, _)| f.clone()).collect(),
        models,
        presets: Method::ALL.map(|m| m.name()).to_vec(),
        saved: state.store.methods_of(me.id).await?,
        shares: state.store.shares_of(me.id).await?,
        shared: state.store.methods_shared_with(me.id).await?,
        studies: state
            .store
            .visible_studies(me)
            .await?
            .into_iter()
            .map(|s| (s.slug, s.title))
            .collect(),
    })
}

/// A spec that cannot be drawn, with where: `{"error", "path"}` (422). The JSON
/// parser's " at line 1 column N" is left out: it counts in the request's text, which
/// the researcher never sees; the path and the message name the place.
fn spec_error(path: &str, message: &str) -> Response {
    let message = match message.rfind(" at line ") {
        Some(at) if message[at..].contains(" column ") => &message[..at],
        _ => message,
    };
    let mut r = (
        StatusCode::UNPROCESSABLE_ENTITY,
        axum::Json(serde_json::json!({ "error": message, "path": path })),
    )
        .into_response();
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// The spec of a studio request, checked as a stimulus's is, and naming only a model
/// the server lists.
async fn checked_spec(state: &AppState, a: &Access, spec: &serde_json::Value) -> Result<SceneSpec, Response> {
    let spec = SceneSpec::from_json(&spec.to_string()).map_err(|e| match e {
        RenderError::Spec { path, message } => spec_error(&path, &message),
        other => spec_error("(top level)", &other.to_string()),
    })?;
    if !may_use_model(state, a, &spec.model).await {
        return Err(spec_error(
            "model",
            &format!("unknown model: {:?}", crate::store::cut(&spec.model, 100)),
        ));
    }
    Ok(spec)
}

/// Whether `model` is one the experimenter may render: a model the server lists, or
/// an uploaded one they may use (by its file, `models/uploads/<blake3>.obj`).
async fn may_use_model(state: &AppState, a: &Access, model: &str) -> bool {
    match crate::store::upload_hash(model) {
        Some(hash) => state
            .store
            .may_use_upload(&a.session.experimenter, hash)
            .await
            .unwrap_or(false),
        None => super::studies::available_models(state).iter().any(|m| m == model),
    }
}

/// The models the studio offers: the server's, then the uploads one may use, as
/// (file, label) pairs.
pub(super) async fn studio_models(state: &AppState, a: &Access) -> Result<Vec<(String, String)>, HtmlError> {
    let mut out: Vec<(String, String)> = super::studies::available_models(state)
        .into_iter()
        .map(|m| (m.clone(), m))
        .collect();
    for m in state.store.visible_models(&a.session.experimenter).await? {
        out.push((m.file(), format!("{}{}", diaphane_generator::UPLOAD_PREFIX, m.name)));
    }
    Ok(out)
}

#[derive(Deserialize)]
pub struct FrameRequest {
    spec: serde_json::Value,
    /// The full-size still (on release): may be as large as a stimulus. Otherwise an
    /// interactive frame, at most [`MAX_FRAME_PIXELS`].
    #[serde(default)]
    still: bool,
    /// `"png"` or `"jpeg"`; absent: the still a PNG (the stimulus's bytes), an
    /// interactive frame a JPEG (a preview, replaced on release).
    #[serde(default)]
    encoding: Option<EncodingName>,
}

#[derive(Clone, Copy, Deserialize)]
#[serde(rename_all = "lowercase")]
enum EncodingName {
    Png,
    Jpeg,
}

/// `POST /admin/studio/frame` `{"csrf", "spec", "still", "encoding"}`: the frame (a
/// still as the stimulus's PNG, an interactive frame as a JPEG), with what
/// it took in `X-Frame` (the stimulus manifest: path, layers, render and encode times)
/// and `X-Server-Ms` (from the request to the encoded frame). One frame in flight per
/// session, 30 a second at most, interactive frames at most 1024²: beyond, 429 +
/// Retry-After. An invalid spec: 422 `{"error", "path"}`, and nothing is rendered.
pub async fn frame(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    body: axum::body::Bytes,
) -> Response {
    let started = Instant::now();
    let req: FrameRequest = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return ApiError::Invalid(format!("a frame request is {{\"spec\": …, \"still\": …}}: {e}")).into_response();
        }
    };
    let spec = match checked_spec(&state, &a, &req.spec).await {
        Ok(s) => s,
        Err(r) => return r,
    };
    if !req.still
        && let Err(r) = at_most(&spec, MAX_FRAME_PIXELS, "an interactive frame is", "")
    {
        return r;
    }
    let _slot = match state.studio.take(&a.session.csrf_token) {
        Ok(slot) => slot,
        Err(wait) => {
            return ApiError::Shed(wait, "one studio frame at a time, at most 30 a second".into()).into_response();
        }
    };
    let encoding = match req.encoding {
        Some(EncodingName::Png) => FrameEncoding::Png,
        Some(EncodingName::Jpeg) => FrameEncoding::INTERACTIVE,
        None if req.still => FrameEncoding::Png,
        // JPEG has no alpha: a see-through background is previewed as PNG.
        None if spec.background.0[3] < 1.0 => FrameEncoding::Png,
        None => FrameEncoding::INTERACTIVE,
    };
    let frame = match state.worker.frame(&spec, encoding).await {
        Ok(f) => f,
        Err(e) => return ApiError::from(e).into_response(),
    };
    let mut r = (StatusCode::OK, frame.bytes).into_response();
    let h = r.headers_mut();
    h.insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static(frame.encoding.content_type()),
    );
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if let Some(v) = serde_json::to_string(&frame.manifest)
        .ok()
        .and_then(|m| HeaderValue::from_str(&m).ok())
    {
        h.insert("x-frame", v);
    }
    if let Ok(v) = HeaderValue::from_str(&format!("{:.2}", started.elapsed().as_secs_f64() * 1e3)) {
        h.insert("x-server-ms", v);
    }
    r
}

#[derive(Deserialize)]
pub struct PickRequest {
    spec: serde_json::Value,
    /// Continuous pixel coordinates in the spec's own size (pixel centres at +0.5).
    x: f64,
    y: f64,
}

/// `POST /admin/studio/pick` `{"csrf", "spec", "x", "y"}`: the model's surface under a
/// pixel of the view, where a clicked label goes: `{"position", "normal", "mesh",
/// "model_units_per_pixel"}` in the model's coordinates, by the exact ray cast
/// (`Reference::surface_at`); 404 where the pixel shows no model. On the CPU, not the
/// render worker, so it never delays a stimulus; it takes the session's one slot.
pub async fn pick(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    body: axum::body::Bytes,
) -> Response {
    let req: PickRequest = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return ApiError::Invalid(format!("a pick is {{\"spec\": …, \"x\": …, \"y\": …}}: {e}")).into_response();
        }
    };
    let spec = match checked_spec(&state, &a, &req.spec).await {
        Ok(s) => s,
        Err(r) => return r,
    };
    let [w, h] = spec.size;
    if !(req.x.is_finite()
        && req.y.is_finite()
        && (0.0..=f64::from(w)).contains(&req.x)
        && (0.0..=f64::from(h)).contains(&req.y))
    {
        return spec_error(
            "x",
            &format!("the point ({}, {}) is outside the {w} × {h} view", req.x, req.y),
        );
    }
    // The session's one slot is held by a task that runs the cast to its end, so a
    // request given up on cannot leave casts piling up behind it.
    let (task_state, key) = (state.clone(), a.session.csrf_token.clone());
    let picked = tokio::spawn(async move {
        let Ok(_slot) = task_state.studio.take(&key) else {
            return Err(ApiError::Shed(
                1,
                "one studio request at a time, at most 30 a second".into(),
            ));
        };
        let models = task_state.models.clone();
        tokio::task::spawn_blocking(move || -> Result<_, RenderError> {
            let scene = diaphane_renderer::Scene::resolve(spec, &models)?;
            Ok(diaphane_renderer::Reference::new(&scene).surface_at(req.x, req.y))
        })
        .await
        .map_err(|e| ApiError::Internal(format!("picking a point: {e}")))?
        .map_err(|e| ApiError::from(crate::worker::StimulusError::Failed(e.to_string())))
    })
    .await;
    match picked {
        Ok(Ok(Some(point))) => axum::Json(point).into_response(),
        Ok(Ok(None)) => ApiError::NotFound("no part of the model is under this point".into()).into_response(),
        Ok(Err(e)) => e.into_response(),
        Err(e) => ApiError::Internal(format!("picking a point: {e}")).into_response(),
    }
}

#[derive(Deserialize)]
pub struct MeshesQuery {
    model: String,
}

/// `GET /admin/studio/meshes?model=models/…`: the model's meshes (OBJ objects or
/// groups) with their triangle counts, for the per-mesh controls. Only a model the
/// server lists (anything else: "unknown model", whether or not the file exists).
pub async fn meshes(
    State(state): State<Arc<AppState>>,
    Extension(_a): Extension<Access>,
    axum::extract::Query(q): axum::extract::Query<MeshesQuery>,
) -> Response {
    if !may_use_model(&state, &_a, &q.model).await {
        return ApiError::NotFound(format!("unknown model: {:?}", crate::store::cut(&q.model, 100))).into_response();
    }
    let models = state.models.clone();
    let loaded = tokio::task::spawn_blocking(move || models.load(&q.model)).await;
    match loaded {
        Ok(Ok(m)) => axum::Json(serde_json::json!({
            "meshes": m.meshes.iter().map(|x| serde_json::json!({"name": x.name, "triangles": x.triangles.len()})).collect::<Vec<_>>()
        }))
        .into_response(),
        Ok(Err(e)) => ApiError::Internal(format!("loading a listed model: {e}")).into_response(),
        Err(e) => ApiError::Internal(e.to_string()).into_response(),
    }
}

#[derive(Deserialize)]
pub struct MeasureRequest {
    spec: serde_json::Value,
}

/// 429 + Retry-After for a view of more than `max` pixels, saying what it is (`what`)
/// and what to do (`instead`).
fn at_most(spec: &SceneSpec, max: u64, what: &str, instead: &str) -> Result<(), Response> {
    let pixels = u64::from(spec.size[0]) * u64::from(spec.size[1]);
    if pixels <= max {
        return Ok(());
    }
    let side = (max as f64).sqrt() as u64;
    Err(ApiError::Shed(
        1,
        format!("{what} at most {max} pixels ({side}²); this one is {pixels}{instead}"),
    )
    .into_response())
}

/// A `{"csrf", "spec"}` request's spec, as written and checked (`what` names the
/// request in the error of a body that is not that).
async fn spec_request(
    state: &AppState,
    a: &Access,
    body: &[u8],
    what: &str,
) -> Result<(serde_json::Value, SceneSpec), Response> {
    let req: MeasureRequest = serde_json::from_slice(body)
        .map_err(|e| ApiError::Invalid(format!("{what} is {{\"spec\": …}}: {e}")).into_response())?;
    let spec = checked_spec(state, a, &req.spec).await?;
    Ok((req.spec, spec))
}

/// The one slot of the costly studio jobs, the accuracy measurement and the export: one
/// at a time on the whole server (429 + Retry-After while it is taken).
fn costly_slot(state: &AppState) -> Result<tokio::sync::OwnedSemaphorePermit, Response> {
    state.studio_measuring.clone().try_acquire_owned().map_err(|_| {
        ApiError::Shed(
            5,
            "another accuracy measurement or export is running on this server; try again in a few seconds".into(),
        )
        .into_response()
    })
}

/// `POST /admin/studio/accuracy` `{"csrf", "spec"}`: the view measured at every layer
/// budget against its exact stack (`measure_spec`, as the budgets page does): JSON
/// `{"cases", "summary", "chart"}` (the chart an SVG of error against time). One at a
/// time on the whole server, at most 512² (beyond either: 429 + Retry-After).
pub async fn accuracy(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    body: axum::body::Bytes,
) -> Response {
    let (_, spec) = match spec_request(&state, &a, &body, "a measurement request").await {
        Ok(r) => r,
        Err(r) => return r,
    };
    if let Err(r) = at_most(
        &spec,
        MAX_MEASURE_PIXELS,
        "the studio measures views of",
        ": make it smaller",
    ) {
        return r;
    }
    let one = match costly_slot(&state) {
        Ok(slot) => slot,
        Err(r) => return r,
    };
    // In a task of its own, holding the slot: a request given up on (a closed tab)
    // keeps the slot until its job is done, so it cannot be re-sent into a queue.
    let worker = state.worker.clone();
    let measured = tokio::spawn(async move {
        let measured = worker.measure_for_studio(&spec).await;
        drop(one);
        measured
    })
    .await;
    let measured = match measured {
        Ok(Ok(m)) => m,
        Ok(Err(e)) => return ApiError::from(e).into_response(),
        Err(e) => return ApiError::Internal(format!("measuring: {e}")).into_response(),
    };
    let (cases, summary) = measured.as_ref();
    // The chart is titled by method: a studio view without a preset is "this view".
    let label = if summary.method.is_empty() {
        "this view"
    } else {
        summary.method.as_str()
    };
    let mut named = cases.clone();
    for c in &mut named {
        c.method = label.to_string();
    }
    let chart = diaphane_study::plot::budget_chart(&named, label);
    let mut r = axum::Json(serde_json::json!({ "cases": cases, "summary": summary, "chart": chart })).into_response();
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    r
}

/// A scratch directory removed when dropped (an export's files, once zipped).
struct Scratch(std::path::PathBuf);

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Zips every file under `dir` by its path there, `scene.json` (the spec as asked)
/// first. PNGs are stored as they are (already deflated); the JSON is deflated.
fn zip_dir(dir: &std::path::Path, spec_json: &str) -> std::io::Result<Vec<u8>> {
    use std::io::Write;
    use zip::write::SimpleFileOptions;
    let mut zip = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let deflated = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Deflated);
    let stored = SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    zip.start_file("scene.json", deflated)?;
    zip.write_all(spec_json.as_bytes())?;
    let mut files = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for entry in std::fs::read_dir(&d)? {
            let path = entry?.path();
            if path.is_dir() {
                todo.push(path);
            } else {
                files.push(path);
            }
        }
    }
    files.sort();
    for path in files {
        let name = path
            .strip_prefix(dir)
            .map_err(std::io::Error::other)?
            .to_string_lossy()
            .replace('\\', "/");
        let options = if name.ends_with(".png") { stored } else { deflated };
        zip.start_file(name, options)?;
        zip.write_all(&std::fs::read(&path)?)?;
    }
    Ok(zip.finish()?.into_inner())
}

/// `POST /admin/studio/export` `{"csrf", "spec"}`: the 2.5D export of the view as a zip
/// of what `diaphane render` writes (`composite.png`, `normals.png`, `layers/`,
/// `manifest.json`, without timings, so the same spec gives the same files) and the
/// spec as `scene.json`. Rendered in the studio lane with every layer; with the accuracy
/// measurement, one of the costly studio jobs: one at a time server-wide (429 beyond).
pub async fn export(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    body: axum::body::Bytes,
) -> Response {
    let (written, spec) = match spec_request(&state, &a, &body, "an export request").await {
        Ok(r) => r,
        Err(r) => return r,
    };
    if let Err(r) = at_most(
        &spec,
        MAX_EXPORT_PIXELS,
        "the studio exports views of",
        ": make it smaller, or use `diaphane render`",
    ) {
        return r;
    }
    let one = match costly_slot(&state) {
        Ok(slot) => slot,
        Err(r) => return r,
    };
    // The render, the zip and the removal of the scratch directory run to their end in
    // a task of their own, holding the slot, whether or not the request is still there.
    let worker = state.worker.clone();
    let spec_json = serde_json::to_string_pretty(&written).unwrap_or_default();
    let zipped = tokio::spawn(async move {
        let failed = |e: String| crate::worker::StimulusError::Failed(format!("zipping the export: {e}"));
        let dir =
            Scratch(std::env::temp_dir().join(format!("diaphane-studio-export-{}", crate::store::random_token())));
        worker.export_for_studio(&spec, dir.0.clone()).await?;
        let zipped = tokio::task::spawn_blocking(move || {
            let zipped = zip_dir(&dir.0, &spec_json);
            drop(dir);
            zipped
        })
        .await
        .map_err(|e| failed(e.to_string()))?
        .map_err(|e| failed(e.to_string()));
        drop(one);
        zipped
    })
    .await;
    match zipped {
        Ok(Ok(bytes)) => {
            let mut r = (StatusCode::OK, bytes).into_response();
            let h = r.headers_mut();
            h.insert(header::CONTENT_TYPE, HeaderValue::from_static("application/zip"));
            h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
            h.insert(
                header::CONTENT_DISPOSITION,
                HeaderValue::from_static("attachment; filename=\"studio-view.zip\""),
            );
            r
        }
        Ok(Err(e)) => ApiError::from(e).into_response(),
        Err(e) => ApiError::Internal(format!("exporting: {e}")).into_response(),
    }
}

#[derive(Deserialize)]
pub struct SaveMethod {
    name: String,
    #[serde(default)]
    description: String,
    spec: serde_json::Value,
}

/// `POST /admin/studio/methods` `{"csrf", "name", "description", "spec"}`: saves the
/// design as a method of one's own: 201 `{"id", "name"}`; a name in use 409; a bad
/// name or spec 422.
pub async fn save(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    body: axum::body::Bytes,
) -> Response {
    let req: SaveMethod = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => {
            return ApiError::Invalid(format!(
                "a saved method is {{\"name\", \"description\", \"spec\"}}: {e}"
            ))
            .into_response();
        }
    };
    // Checked as a stimulus's spec, and kept as the researcher wrote it (the opacity in
    // the text syntax they typed, not its parsed form), so the studio reopens it as it was.
    let spec = match checked_spec(&state, &a, &req.spec).await {
        Ok(s) => s,
        Err(r) => return r,
    };
    let text = req.spec.to_string();
    let name = req.name.trim();
    // What a study will make of it: a method of one's own, validated as one enters a
    // recipe (its name, and its appearance fields through the spec parser).
    if let Err(e) = diaphane_renderer::OwnMethod::from_spec(name, req.description.trim(), &spec) {
        return spec_error(&e.path, &e.message);
    }
    match state
        .store
        .save_method(a.session.experimenter.id, name, req.description.trim(), &text)
        .await
    {
        Ok(id) => {
            tracing::info!(experimenter = a.session.experimenter.id, method = name, "method saved");
            (
                StatusCode::CREATED,
                axum::Json(serde_json::json!({ "id": id, "name": name })),
            )
                .into_response()
        }
        Err(e) => ApiError::from(e).into_response(),
    }
}

/// `GET /admin/studio/methods/{id}`: a saved method as JSON: one's own, or one shared
/// with a study one is on (any other: 404, as one that does not exist).
pub async fn saved(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
) -> Result<axum::Json<SavedMethod>, HtmlError> {
    let id: i64 = id
        .parse()
        .map_err(|_| HtmlError(ApiError::NotFound("no such saved method".into())))?;
    Ok(axum::Json(state.store.method_for(a.session.experimenter.id, id).await?))
}

#[derive(Deserialize)]
pub struct ShareRequest {
    study: String,
}

/// `POST /admin/studio/methods/{id}/share` and `…/unshare` `{"csrf", "study"}`: the
/// owner shares the method with a study they are on (its members may then open it), or
/// stops sharing it. Someone else's method: 404; a study one is not on: 404, as one that
/// does not exist. Answers the method's shares.
pub async fn share(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
    body: axum::body::Bytes,
) -> Response {
    set_share(&state, &a, &id, &body, true).await
}

pub async fn unshare(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path(id): Path<String>,
    body: axum::body::Bytes,
) -> Response {
    set_share(&state, &a, &id, &body, false).await
}

async fn set_share(state: &AppState, a: &Access, id: &str, body: &[u8], on: bool) -> Response {
    let me = &a.session.experimenter;
    let Ok(id) = id.parse::<i64>() else {
        return ApiError::NotFound("no such saved method".into()).into_response();
    };
    let req: ShareRequest = match serde_json::from_slice(body) {
        Ok(r) => r,
        Err(e) => return ApiError::Invalid(format!("a share is {{\"study\": slug}}: {e}")).into_response(),
    };
    let not_on = || {
        ApiError::NotFound(format!(
            "no study {:?} that you are on",
            crate::store::cut(&req.study, 100)
        ))
    };
    let study = match state.store.study(&req.study).await {
        Ok(s) => s,
        Err(crate::store::StoreError::NotFound(_)) => return not_on().into_response(),
        Err(e) => return ApiError::from(e).into_response(),
    };
    // Sharing needs a place on the study; stopping does not (an owner who has left a
    // study can still take their method back from it).
    match state.store.role(study.id, me.id).await {
        Ok(Some(_)) => {}
        Ok(None) if me.is_admin || !on => {}
        Ok(None) => return not_on().into_response(),
        Err(e) => return ApiError::from(e).into_response(),
    }
    let done = if on {
        state.store.share_method(me.id, id, study.id).await
    } else {
        state.store.unshare_method(me.id, id, study.id).await
    };
    if let Err(e) = done {
        return ApiError::from(e).into_response();
    }
    match state.store.shares_of(me.id).await {
        Ok(all) => axum::Json(serde_json::json!({
            "shares": all.into_iter().filter(|s| s.method_id == id).collect::<Vec<_>>()
        }))
        .into_response(),
        Err(e) => ApiError::from(e).into_response(),
    }
}

/// `POST /admin/studio/states` `{"csrf", "spec"}`: keeps a state too long for a link's
/// fragment: 201 `{"id"}` (the same id for the same spec); the link is
/// `/admin/studio#state={id}`. The spec is checked as a frame's is.
pub async fn save_state(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    body: axum::body::Bytes,
) -> Response {
    let (written, _) = match spec_request(&state, &a, &body, "a studio state").await {
        Ok(r) => r,
        Err(r) => return r,
    };
    match state
        .store
        .save_studio_state(a.session.experimenter.id, &written.to_string())
        .await
    {
        Ok(id) => (StatusCode::CREATED, axum::Json(serde_json::json!({ "id": id }))).into_response(),
        Err(e) => ApiError::from(e).into_response(),
    }
}

/// `GET /admin/studio/states/{id}`: a kept state's spec, `{"spec"}`, for any logged-in
/// experimenter with the link (it holds a view, no data).
pub async fn state_of(
    State(state): State<Arc<AppState>>,
    Extension(_a): Extension<Access>,
    Path(id): Path<String>,
) -> Response {
    if id.len() != 32 || !id.bytes().all(|b| b.is_ascii_hexdigit()) {
        return ApiError::NotFound("no such studio state".into()).into_response();
    }
    match state.store.studio_state(&id.to_ascii_lowercase()).await {
        Ok(text) => match serde_json::from_str::<serde_json::Value>(&text) {
            Ok(spec) => axum::Json(serde_json::json!({ "spec": spec })).into_response(),
            Err(e) => ApiError::Internal(format!("a kept studio state is not JSON: {e}")).into_response(),
        },
        Err(e) => ApiError::from(e).into_response(),
    }
}
