//! The pages' scripts and styles, compiled into the binary and served from one table.
//! The participant's page is ES modules loaded by the browser itself (no build step);
//! the CSP's `script-src 'self'` allows them.

use axum::extract::Path;
use axum::http::{HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};

use super::ApiError;

const JS: &str = "text/javascript; charset=utf-8";
const CSS: &str = "text/css; charset=utf-8";

/// Every static file: its name under `/static/`, its content and its type. The vendored
/// @fluent/bundle (web/static/vendor/fluent/) is served flat, as `fluent-*.js` (its
/// imports name those), and the participant's catalogues as `participant.{lang}.ftl`.
pub const STATIC_FILES: [(&str, &str, &str); 28] = [
    ("main.js", include_str!("../../../web/static/main.js"), JS),
    ("net.js", include_str!("../../../web/static/net.js"), JS),
    ("outbox.js", include_str!("../../../web/static/outbox.js"), JS),
    ("gauge.js", include_str!("../../../web/static/gauge.js"), JS),
    ("device.js", include_str!("../../../web/static/device.js"), JS),
    ("text.js", include_str!("../../../web/static/text.js"), JS),
    ("answers.js", include_str!("../../../web/static/answers.js"), JS),
    ("trials.js", include_str!("../../../web/static/trials.js"), JS),
    ("screens.js", include_str!("../../../web/static/screens.js"), JS),
    ("problems.js", include_str!("../../../web/static/problems.js"), JS),
    ("i18n.js", include_str!("../../../web/static/i18n.js"), JS),
    (
        "fluent-bundle.js",
        include_str!("../../../web/static/vendor/fluent/fluent-bundle.js"),
        JS,
    ),
    (
        "fluent-resource.js",
        include_str!("../../../web/static/vendor/fluent/fluent-resource.js"),
        JS,
    ),
    (
        "fluent-resolver.js",
        include_str!("../../../web/static/vendor/fluent/fluent-resolver.js"),
        JS,
    ),
    (
        "fluent-scope.js",
        include_str!("../../../web/static/vendor/fluent/fluent-scope.js"),
        JS,
    ),
    (
        "fluent-types.js",
        include_str!("../../../web/static/vendor/fluent/fluent-types.js"),
        JS,
    ),
    (
        "fluent-builtins.js",
        include_str!("../../../web/static/vendor/fluent/fluent-builtins.js"),
        JS,
    ),
    (
        "fluent-memoizer.js",
        include_str!("../../../web/static/vendor/fluent/fluent-memoizer.js"),
        JS,
    ),
    (
        "participant.en.ftl",
        include_str!("../../../locales/en/participant.ftl"),
        "text/plain; charset=utf-8",
    ),
    (
        "participant.cs.ftl",
        include_str!("../../../locales/cs/participant.ftl"),
        "text/plain; charset=utf-8",
    ),
    ("study.css", include_str!("../../../web/static/study.css"), CSS),
    ("admin.css", include_str!("../../../web/static/admin.css"), CSS),
    ("admin.js", include_str!("../../../web/static/admin.js"), JS),
    ("studio.js", include_str!("../../../web/static/studio.js"), JS),
    (
        "studio-meshes.js",
        include_str!("../../../web/static/studio-meshes.js"),
        JS,
    ),
    ("studio-net.js", include_str!("../../../web/static/studio-net.js"), JS),
    ("studio-spec.js", include_str!("../../../web/static/studio-spec.js"), JS),
    (
        "studio-stats.js",
        include_str!("../../../web/static/studio-stats.js"),
        JS,
    ),
];

/// The site's icon, as browsers ask for it at `/favicon.ico` on every page (a 32×32
/// PNG in an ICO container), and as the pages link it (SVG).
const FAVICON_ICO: &[u8] = include_bytes!("../../../web/static/favicon.ico");
const FAVICON_SVG: &str = include_str!("../../../web/static/favicon.svg");

/// `/favicon.ico` (and `/static/favicon.svg`): the icon, cached for a day.
pub async fn favicon() -> Response {
    icon(FAVICON_ICO.to_vec(), "image/x-icon")
}

fn icon(body: Vec<u8>, kind: &'static str) -> Response {
    let mut r = (StatusCode::OK, body).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("public, max-age=86400"));
    r
}

/// `/static/{file}`: one of [`STATIC_FILES`], revalidated on every load (`no-cache`), so
/// that a deploy reaches every page at once.
pub async fn static_file(Path(file): Path<String>) -> Result<Response, ApiError> {
    if file == "favicon.svg" {
        return Ok(icon(FAVICON_SVG.as_bytes().to_vec(), "image/svg+xml"));
    }
    let Some((_, body, kind)) = STATIC_FILES.iter().find(|(name, _, _)| *name == file) else {
        return Err(ApiError::NotFound(format!("no static file {file:?}")));
    };
    let mut r = (StatusCode::OK, *body).into_response();
    r.headers_mut()
        .insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    r.headers_mut()
        .insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(r)
}
