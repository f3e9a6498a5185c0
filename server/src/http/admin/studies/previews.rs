//! Previews of a study's stimuli rendered on demand, and what layer budgets cost.

use super::*;

pub(crate) struct PreviewView {
    pub(crate) model: String,
    pub(crate) scene: String,
    pub(crate) methods: Vec<(usize, String)>,
}

#[derive(Template)]
#[template(path = "admin/previews.html")]
pub(crate) struct PreviewsPage<'a> {
    pub(crate) me: &'a Experimenter,
    pub(crate) csrf: &'a str,
    pub(crate) slug: &'a str,
    pub(crate) title: &'a str,
    pub(crate) previews: Vec<PreviewView>,
}

/// One shape scene and one depth scene per model, in every method.
pub async fn previews(Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    let p = &study.package;
    let methods: Vec<(usize, String)> = p.methods.iter().map(|m| m.name().to_string()).enumerate().collect();
    let mut previews = Vec::new();
    for model in p.models.iter().map(|m| &m.name) {
        for task in [Task::Shape, Task::Depth, Task::Text] {
            if let Some(s) = p.scenes.iter().find(|s| &s.model_name == model && s.task == task) {
                previews.push(PreviewView {
                    model: format!("{model}{}", if s.practice { " (practice)" } else { "" }),
                    scene: s.id.clone(),
                    methods: methods.clone(),
                });
            }
        }
    }
    html(PreviewsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &study.slug,
        title: &study.title,
        previews,
    })
}

/// The stimulus of a scene of the study in one method: its spec and content hash (the
/// spec recorded for `/stimuli/{hash}.png` too).
pub(crate) async fn preview_spec(
    state: &Arc<AppState>,
    a: &Access,
    scene: &str,
    method: usize,
) -> Result<(String, diaphane_renderer::SceneSpec, String), HtmlError> {
    let study = a.study()?;
    let p = &study.package;
    let s = p
        .scenes
        .iter()
        .find(|s| s.id == scene)
        .ok_or_else(|| HtmlError(ApiError::NotFound(format!("no scene {scene:?} in this study"))))?;
    let m = p
        .methods
        .get(method)
        .ok_or_else(|| HtmlError(ApiError::NotFound(format!("no method {method} in this study"))))?;
    let spec = m.applied(&s.spec);
    let models = state.models.clone();
    let resolved = spec.clone();
    let name = scene.to_string();
    let hash = tokio::task::spawn_blocking(move || Scene::resolve(resolved, &models).map(|s| s.content_hash))
        .await
        .map_err(internal)?
        .map_err(|e| internal(format!("scene {name}: {e}")))?;
    state.store.remember_stimulus(&hash, &spec).await?;
    Ok((hash, spec, m.name().to_string()))
}

/// A scene of the study in one method, rendered (or taken from the cache) now.
pub async fn preview_image(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, scene, method)): Path<(String, String, usize)>,
) -> Result<Response, HtmlError> {
    let (hash, spec, _) = preview_spec(&state, &a, &scene, method).await?;
    let png = state.worker.get(&hash, &spec).await.map_err(ApiError::from)?;
    Ok(private_png(&png))
}

pub(crate) struct BudgetRow {
    pub(crate) budget: u32,
    pub(crate) time_ms: String,
    pub(crate) mean_error: String,
    pub(crate) max_error: String,
    pub(crate) psnr: String,
    pub(crate) off_pct: String,
}

#[derive(Template)]
#[template(path = "admin/budgets.html")]
pub(crate) struct BudgetsPage<'a> {
    pub(crate) me: &'a Experimenter,
    pub(crate) csrf: &'a str,
    pub(crate) slug: &'a str,
    pub(crate) scene: &'a str,
    pub(crate) method: &'a str,
    pub(crate) depth: u32,
    pub(crate) exact_ms: String,
    pub(crate) smallest: u32,
    pub(crate) smallest_ms: String,
    pub(crate) relative: String,
    pub(crate) timing: &'static str,
    pub(crate) strategy: &'a str,
    pub(crate) rows: Vec<BudgetRow>,
    pub(crate) chart: String,
}

/// What layer budgets cost in accuracy and save in time for one stimulus of the study
/// (the accuracy/time report of `diaphane bench accuracy`, measured by the server's own
/// renderer once per stimulus).
pub async fn preview_budgets(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, scene, method)): Path<(String, String, usize)>,
) -> PageResult {
    let (hash, spec, method_name) = preview_spec(&state, &a, &scene, method).await?;
    let measured = state.worker.measure(&hash, &spec).await.map_err(ApiError::from)?;
    let (cases, summary) = measured.as_ref();
    let rows = cases
        .iter()
        .map(|c| BudgetRow {
            budget: c.budget,
            time_ms: format!("{:.2}", c.time_ms),
            mean_error: format!("{:.3}", c.error.mean_abs * 255.0),
            max_error: format!("{:.0}", c.error.max_abs * 255.0),
            psnr: c.error.psnr_db.map(|p| format!("{p:.1}")).unwrap_or_else(|| "∞".into()),
            off_pct: format!("{:.2}", c.error.pixels_off_pct),
        })
        .collect();
    let mut named = cases.clone();
    for c in &mut named {
        c.scene = scene.clone();
    }
    html(BudgetsPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        slug: &a.study()?.slug,
        scene: &scene,
        method: &method_name,
        depth: summary.depth_complexity,
        exact_ms: format!("{:.2}", summary.exact_ms),
        smallest: summary.smallest_budget,
        smallest_ms: format!("{:.2}", summary.smallest_budget_ms),
        relative: format!("{:.0}", 100.0 * summary.relative_cost),
        timing: summary.timing,
        strategy: &summary.strategy,
        rows,
        chart: diaphane_study::plot::budget_chart(&named, &summary.method),
    })
}
