//! Changing a study: its settings, opening and closing it, deleting a draft, members and
//! exclusions, each refusal said at its field.

use super::*;

/// The settings form's fields as the page shows them.
#[derive(Clone, Debug, Default)]
pub(crate) struct SettingsValues {
    pub(crate) title: String,
    pub(crate) consent_text: String,
    pub(crate) completion_code: String,
    pub(crate) redirect_url: String,
    pub(crate) active_timeout_s: String,
    pub(crate) prolific_study_id: String,
    pub(crate) contact_text: String,
    pub(crate) min_screen: [String; 2],
    pub(crate) min_stimulus_px: String,
    pub(crate) joins_per_address: String,
    pub(crate) max_participants: String,
    pub(crate) resume_by_panel_id: bool,
    pub(crate) fullscreen: bool,
    /// Days after closing; empty: none.
    pub(crate) retention_days: String,
}

impl SettingsValues {
    pub(crate) fn of(study: &crate::store::Study) -> SettingsValues {
        SettingsValues {
            title: study.title.clone(),
            consent_text: study.consent_text.clone(),
            completion_code: study.completion_code.clone(),
            redirect_url: study.redirect_url.clone().unwrap_or_default(),
            active_timeout_s: study.active_timeout_s.to_string(),
            prolific_study_id: study.prolific_study_id.clone().unwrap_or_default(),
            contact_text: study.contact_text.clone(),
            min_screen: study.min_screen.map(|v| v.to_string()),
            min_stimulus_px: study.min_stimulus_px.to_string(),
            joins_per_address: study.joins_per_address.to_string(),
            max_participants: study.max_participants.map(|n| n.to_string()).unwrap_or_default(),
            resume_by_panel_id: study.resume_by_panel_id,
            fullscreen: study.fullscreen,
            retention_days: study.retention_days.map(|d| d.to_string()).unwrap_or_default(),
        }
    }

    /// What was sent, over the study's values for fields the form left out.
    pub(crate) fn sent(f: &SettingsForm, study: &crate::store::Study) -> SettingsValues {
        let mut v = SettingsValues::of(study);
        v.title = f.title.clone();
        v.consent_text = f.consent_text.clone();
        v.completion_code = f.completion_code.clone();
        v.redirect_url = f.redirect_url.clone();
        v.active_timeout_s = f.active_timeout_s.clone();
        v.prolific_study_id = f.prolific_study_id.clone();
        v.contact_text = f.contact_text.clone();
        if let Some(w) = &f.min_screen_width {
            v.min_screen[0] = w.clone();
        }
        if let Some(h) = &f.min_screen_height {
            v.min_screen[1] = h.clone();
        }
        if let Some(x) = &f.min_stimulus_px {
            v.min_stimulus_px = x.clone();
        }
        if let Some(x) = &f.joins_per_address {
            v.joins_per_address = x.clone();
        }
        if let Some(x) = &f.max_participants {
            v.max_participants = x.clone();
        }
        v.resume_by_panel_id = f.resume_by_panel_id.is_some();
        v.fullscreen = f.fullscreen.is_some();
        if let Some(x) = &f.retention_days {
            v.retention_days = x.clone();
        }
        v
    }
}

/// The settings field a refusal is about, from its words (each names its field).
pub(crate) fn settings_field(message: &str) -> &'static str {
    let m = message.to_lowercase();
    [
        ("completion code", "completion_code"),
        ("redirect", "redirect_url"),
        ("timeout", "active_timeout_s"),
        ("prolific", "prolific_study_id"),
        ("contact", "contact_text"),
        ("stimulus", "min_stimulus_px"),
        ("screen", "min_screen"),
        ("width", "min_screen"),
        ("height", "min_screen"),
        ("joins", "joins_per_address"),
        ("retention", "retention_days"),
        ("cap", "max_participants"),
        ("participants", "max_participants"),
        ("consent", "consent_text"),
        ("title", "title"),
    ]
    .into_iter()
    .find(|(word, _)| m.contains(word))
    .map_or("settings", |(_, field)| field)
}

#[derive(Deserialize)]
pub struct SettingsForm {
    pub(crate) title: String,
    pub(crate) consent_text: String,
    pub(crate) completion_code: String,
    pub(crate) redirect_url: String,
    pub(crate) active_timeout_s: String,
    /// Empty: Prolific's ids are not required.
    #[serde(default)]
    pub(crate) prolific_study_id: String,
    #[serde(default)]
    pub(crate) contact_text: String,
    /// Absent: unchanged.
    #[serde(default)]
    pub(crate) min_screen_width: Option<String>,
    #[serde(default)]
    pub(crate) min_screen_height: Option<String>,
    #[serde(default)]
    pub(crate) min_stimulus_px: Option<String>,
    #[serde(default)]
    pub(crate) joins_per_address: Option<String>,
    /// Empty: no cap.
    #[serde(default)]
    pub(crate) max_participants: Option<String>,
    /// The checkbox: present when ticked.
    #[serde(default)]
    pub(crate) fullscreen: Option<String>,
    /// The checkbox: present when ticked.
    #[serde(default)]
    pub(crate) resume_by_panel_id: Option<String>,
    /// Days after closing at which identifiers are erased; empty: none.
    #[serde(default)]
    pub(crate) retention_days: Option<String>,
}

/// A whole number from a form field.
pub(crate) fn whole(name: &str, v: &str) -> Result<i64, HtmlError> {
    v.trim()
        .parse()
        .map_err(|_| invalid(format!("the {name} must be a whole number, got {v:?}")))
}

/// A whole number from a form field where empty means none (no cap, no retention).
pub(crate) fn whole_or_none(name: &str, v: &str) -> Result<Option<i64>, HtmlError> {
    let v = v.trim();
    if v.is_empty() {
        Ok(None)
    } else {
        whole(name, v).map(Some)
    }
}

/// A whole number of pixels from a form field.
pub(crate) fn pixels(name: &str, v: &str) -> Result<i64, HtmlError> {
    v.trim()
        .parse()
        .map_err(|_| invalid(format!("the minimum screen {name} must be whole pixels, got {v:?}")))
}

pub async fn settings(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<SettingsForm>,
) -> PageResult {
    let study = a.study()?;
    match save_settings(&state, study, &f).await {
        Ok(()) => Ok(see_other(&format!("/admin/studies/{}", study.slug))),
        // A refusal the experimenter can fix: the page again, as it was sent, with the
        // problem at its field (422). Anything else is the server's (a plain error page).
        Err(HtmlError(ApiError::Invalid(message))) => {
            let field = settings_field(&message);
            let values = SettingsValues::sent(&f, study);
            let page = overview_page(&state, &a, Some((values, (field, message)))).await?;
            let mut r = page.into_response();
            *r.status_mut() = StatusCode::UNPROCESSABLE_ENTITY;
            Ok(r)
        }
        Err(e) => Err(e),
    }
}

pub(crate) async fn save_settings(
    state: &AppState,
    study: &crate::store::Study,
    f: &SettingsForm,
) -> Result<(), HtmlError> {
    let timeout: i64 = f.active_timeout_s.trim().parse().map_err(|_| {
        invalid(format!(
            "the active timeout must be whole seconds, got {:?}",
            f.active_timeout_s
        ))
    })?;
    let redirect = f.redirect_url.trim();
    let min_screen = match (&f.min_screen_width, &f.min_screen_height) {
        (Some(w), Some(h)) => Some([pixels("width", w)?, pixels("height", h)?]),
        _ => None,
    };
    state
        .store
        .update_settings(
            &study.slug,
            &StudySettings {
                title: Some(f.title.trim().to_string()),
                consent_text: Some(f.consent_text.trim().to_string()),
                completion_code: Some(f.completion_code.trim().to_string()),
                redirect_url: Some((!redirect.is_empty()).then(|| redirect.to_string())),
                active_timeout_s: Some(timeout),
                prolific_study_id: Some(Some(f.prolific_study_id.trim().to_string()).filter(|id| !id.is_empty())),
                contact_text: Some(f.contact_text.trim().to_string()),
                min_screen,
                min_stimulus_px: f
                    .min_stimulus_px
                    .as_deref()
                    .map(|v| pixels("stimulus size", v))
                    .transpose()?,
                fullscreen: Some(f.fullscreen.is_some()),
                resume_by_panel_id: Some(f.resume_by_panel_id.is_some()),
                joins_per_address: f
                    .joins_per_address
                    .as_deref()
                    .map(|v| whole("joins per address", v))
                    .transpose()?,
                max_participants: f
                    .max_participants
                    .as_deref()
                    .map(|v| whole_or_none("participant cap", v))
                    .transpose()?,
                retention_days: f
                    .retention_days
                    .as_deref()
                    .map(|v| whole_or_none("retention days", v))
                    .transpose()?,
                ..StudySettings::default()
            },
        )
        .await?;
    Ok(())
}

#[derive(Deserialize)]
pub struct StatusForm {
    pub(crate) status: String,
}

pub async fn status(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<StatusForm>,
) -> PageResult {
    let study = a.study()?;
    let status = match StudyStatus::parse(&f.status) {
        Some(s @ (StudyStatus::Open | StudyStatus::Closed)) => s,
        _ => return Err(invalid(format!("a study is opened or closed, not {:?}", f.status))),
    };
    // The status is checked above and the study exists (the guard found it): what can
    // still fail is the database.
    state.store.set_status(&study.slug, status).await?;
    tracing::info!(study = %study.slug, status = %f.status, "study status");
    Ok(see_other(&format!("/admin/studies/{}", study.slug)))
}

/// A question before an action that cannot be taken back lightly: a page with the
/// facts and one POST button, so that it works without JavaScript.
#[derive(Template)]
#[template(path = "admin/confirm.html")]
pub(crate) struct ConfirmPage<'a> {
    pub(crate) me: &'a Experimenter,
    pub(crate) csrf: &'a str,
    pub(crate) heading: String,
    pub(crate) lines: Vec<String>,
    pub(crate) action: String,
    pub(crate) fields: Vec<(&'static str, String)>,
    pub(crate) button: String,
    pub(crate) button_class: &'static str,
    pub(crate) back: String,
}

/// Who is in a study now, by what the monitor shows, pilots apart.
pub(crate) struct Attendance {
    pub(crate) taking_part: usize,
    pub(crate) finished: usize,
    pub(crate) pilots: usize,
}

pub(crate) async fn attendance(state: &AppState, study_id: i64) -> Result<Attendance, HtmlError> {
    let list = state.store.participants_overview(study_id, unix_now()).await?;
    let real = || list.iter().filter(|r| !r.pilot);
    Ok(Attendance {
        taking_part: real()
            .filter(|r| matches!(r.activity, "started" | "in progress"))
            .count(),
        finished: real().filter(|r| r.activity == "finished").count(),
        pilots: list.iter().filter(|r| r.pilot).count(),
    })
}

pub(crate) fn people(n: usize) -> String {
    match n {
        1 => "1 participant".into(),
        n => format!("{n} participants"),
    }
}

#[derive(Deserialize)]
pub struct ConfirmStatusQuery {
    pub(crate) to: String,
}

/// `GET /admin/studies/{slug}/status?to=open|closed`: what opening or closing means
/// now, and the button that does it.
pub async fn confirm_status(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    axum::extract::Query(q): axum::extract::Query<ConfirmStatusQuery>,
) -> PageResult {
    let study = a.study()?;
    let to = match StudyStatus::parse(&q.to) {
        Some(s @ (StudyStatus::Open | StudyStatus::Closed)) => s,
        _ => return Err(invalid(format!("a study is opened or closed, not {:?}", q.to))),
    };
    let now = attendance(&state, study.id).await?;
    let mut lines = Vec::new();
    let (heading, button) = match to {
        StudyStatus::Open => {
            lines.push(format!(
                "Anyone with the link /s/{} can then join, and is assigned a Latin-square cell. {} finished before; {} taking part now.",
                study.slug,
                people(now.finished),
                match now.taking_part {
                    0 => "nobody is".to_string(),
                    1 => "1 is".into(),
                    n => format!("{n} are"),
                }
            ));
            if now.pilots > 0 {
                lines.push(format!(
                    "The study has {} pilot {}: they stay out of the statistics and the default exports, and can be deleted from the study's page.",
                    now.pilots,
                    if now.pilots == 1 { "run" } else { "runs" }
                ));
            }
            (
                format!("Open “{}” for participants?", study.title),
                "Open for participants",
            )
        }
        _ => {
            lines.push(format!(
                "{} taking part right now: they can finish, and their answers are stored; nobody new can join. {} finished.",
                match now.taking_part {
                    0 => "Nobody is".to_string(),
                    1 => "1 participant is".into(),
                    n => format!("{n} participants are"),
                },
                people(now.finished)
            ));
            lines.push("A closed study can be opened again.".into());
            (format!("Close “{}”?", study.title), "Close the study")
        }
    };
    html(ConfirmPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        heading,
        lines,
        action: format!("/admin/studies/{}/status", study.slug),
        fields: vec![("status", to.as_str().to_string())],
        button: button.into(),
        button_class: if to == StudyStatus::Open { "primary" } else { "danger" },
        back: format!("/admin/studies/{}", study.slug),
    })
}

/// `GET /admin/studies/{slug}/delete`: what deleting the draft takes with it (its pilot
/// runs), before the button that does it. To generate a draft again, it is deleted and
/// its recipe generated anew.
pub async fn confirm_delete(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    let now = attendance(&state, study.id).await?;
    let mut lines = vec![format!(
        "The draft, its scenes and its settings are deleted; its slug {:?} is free again for a new draft (generate the recipe again to regenerate it).",
        study.slug
    )];
    lines.push(match now.pilots {
        0 => "It has no pilot runs.".to_string(),
        1 => "Its 1 pilot run is deleted with it, with every answer it recorded.".into(),
        n => format!("Its {n} pilot runs are deleted with it, with every answer they recorded."),
    });
    html(ConfirmPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        heading: format!("Delete the draft “{}”?", study.title),
        lines,
        action: format!("/admin/studies/{}/delete", study.slug),
        fields: vec![],
        button: "Delete this draft".into(),
        button_class: "danger",
        back: format!("/admin/studies/{}", study.slug),
    })
}

pub async fn delete(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    state.store.delete_draft(study.id).await?;
    Ok(see_other("/admin"))
}

#[derive(Deserialize)]
pub struct MemberForm {
    pub(crate) email: String,
    /// `owner`, `member` or `remove`.
    pub(crate) role: String,
}

pub async fn members(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(f): Form<MemberForm>,
) -> PageResult {
    let study = a.study()?;
    match set_member(&state, study, &f).await {
        Ok(()) => Ok(see_other(&format!("/admin/studies/{}", study.slug))),
        // The page again with the address kept and the reason beside the form, in the
        // status the refusal has (404: no such account, 409: the last owner, 422).
        Err(HtmlError(e @ (ApiError::Invalid(_) | ApiError::NotFound(_) | ApiError::Conflict(_)))) => {
            let status = e.status();
            let page = overview_page_with(
                &state,
                &a,
                None,
                Some(MembersProblem {
                    email: f.email.clone(),
                    role: f.role.clone(),
                    message: e.public_message(),
                }),
            )
            .await?;
            let mut r = page.into_response();
            *r.status_mut() = status;
            Ok(r)
        }
        Err(e) => Err(e),
    }
}

/// The members form as it was sent, and why it was refused.
pub(crate) struct MembersProblem {
    pub(crate) email: String,
    pub(crate) role: String,
    pub(crate) message: String,
}

pub(crate) async fn set_member(state: &AppState, study: &crate::store::Study, f: &MemberForm) -> Result<(), HtmlError> {
    let role = match f.role.as_str() {
        "remove" => None,
        r => Some(Role::parse(r).ok_or_else(|| invalid(format!("a role is owner or member, not {r:?}")))?),
    };
    let who = state
        .store
        .experimenter_by_email(&f.email)
        .await?
        .ok_or_else(|| HtmlError(StoreError::NotFound(format!("no account for {:?}", f.email.trim())).into()))?;
    state.store.set_role(study.id, who.id, role).await?;
    Ok(())
}

#[derive(Deserialize)]
pub struct ExclusionForm {
    /// `1` excludes, `0` restores.
    pub(crate) excluded: String,
    /// Why (required to exclude; stored, shown in the monitor and exported).
    #[serde(default)]
    pub(crate) reason: String,
}

pub async fn exclusion(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Path((_, id)): Path<(String, i64)>,
    Form(f): Form<ExclusionForm>,
) -> PageResult {
    let study = a.study()?;
    // The participant must be this study's: an owner of one study cannot touch another's.
    if state.store.participant_study(id).await? != study.id {
        return Err(StoreError::NotFound(format!("no participant {id} in this study")).into());
    }
    let reason = match f.excluded.as_str() {
        "1" => Some(f.reason.as_str()),
        "0" => None,
        v => return Err(invalid(format!("excluded is 1 or 0, not {v:?}"))),
    };
    state.store.set_excluded(id, reason).await?;
    tracing::info!(study = %study.slug, participant = id, reason, "exclusion");
    Ok(see_other(&format!("/admin/studies/{}#participants", study.slug)))
}
