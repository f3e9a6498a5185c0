//! A study's overview: design, parts, Latin-square fill, participants, problems,
//! settings and members, as the monitor shows them.

use super::*;

pub(crate) struct RowView {
    pub(crate) number: usize,
    pub(crate) order: String,
    pub(crate) cells: Vec<i64>,
}

pub(crate) struct PartView {
    pub(crate) name: &'static str,
    pub(crate) variables: &'static str,
    pub(crate) trials: usize,
    /// Attention checks among them (not counted, not analysed).
    pub(crate) checks: usize,
    pub(crate) practice: usize,
}

pub(crate) struct ParticipantView {
    pub(crate) id: i64,
    pub(crate) external_id: String,
    pub(crate) row: i64,
    pub(crate) method: String,
    pub(crate) activity: &'static str,
    pub(crate) age: String,
    pub(crate) gender: String,
    pub(crate) progress: String,
    pub(crate) last_seen: String,
    /// When they agreed to take part (UTC), and how long they have taken so far (to
    /// finishing, or to when they were last seen).
    pub(crate) started: String,
    pub(crate) duration: String,
    pub(crate) excluded: bool,
    pub(crate) exclusion_reason: String,
    pub(crate) pilot: bool,
    /// Withdrew keeping their answers: no Restore (their choice).
    pub(crate) withdrawn: bool,
}

/// An RFC 3339 UTC time as the monitor shows it: `2026-12-17 04:34:10`.
pub(crate) fn shown_utc(t: &str) -> String {
    t.replacen('T', " ", 1).trim_end_matches('Z').to_string()
}

/// A duration as a person reads it: `42 s`, `7 min 05 s`, `2 h 03 min`.
pub fn human_duration(secs: i64) -> String {
    let secs = secs.max(0);
    match secs {
        0..60 => format!("{secs} s"),
        60..3600 => format!("{} min {:02} s", secs / 60, secs % 60),
        _ => format!("{} h {:02} min", secs / 3600, secs / 60 % 60),
    }
}

#[derive(Template)]
#[template(path = "admin/study.html")]
pub(crate) struct OverviewPage<'a> {
    pub(crate) me: &'a Experimenter,
    pub(crate) csrf: &'a str,
    pub(crate) owner: bool,
    pub(crate) slug: &'a str,
    pub(crate) title: &'a str,
    pub(crate) status: &'a str,
    /// The settings form's values: the study's, or what was sent when saving failed.
    pub(crate) form: SettingsValues,
    /// Why saving the settings failed (`field`, `message`); the form keeps what was sent.
    pub(crate) settings_problem: Option<(&'static str, String)>,
    /// Why the members form was refused, with what it said.
    pub(crate) members_problem: Option<MembersProblem>,
    /// The newest problems participants' pages reported.
    pub(crate) problems: Vec<ProblemView>,
    /// When the page was made (UTC), for the monitor's "as of".
    pub(crate) now: String,
    pub(crate) models: Vec<String>,
    pub(crate) methods: Vec<String>,
    /// Each method's definition, as the package stores it.
    pub(crate) definitions: Vec<MethodView>,
    pub(crate) rows: Vec<RowView>,
    pub(crate) parts: Vec<PartView>,
    pub(crate) participants: Vec<ParticipantView>,
    pub(crate) counts: Vec<(&'static str, usize)>,
    pub(crate) members: Vec<(String, &'static str)>,
    pub(crate) can_delete: bool,
    /// The cells a pilot run may take: (`ROW-METHOD`, 1-based, and how it reads).
    pub(crate) pilot_cells: Vec<(String, String)>,
    pub(crate) pilots: usize,
    /// The expected duration the consent screen states, and where its medians come from.
    pub(crate) estimate: crate::consent::Estimate,
    /// The study's language: the consent sentence is quoted as participants read it.
    pub(crate) language: diaphane_i18n::Language,
    /// When retention erases (or erased) the identifiers, in words.
    pub(crate) retention: String,
    /// The study's tombstones (erased participants), newest first.
    pub(crate) tombstones: Vec<crate::store::Tombstone>,
}

/// A study's method as the overview shows it.
pub(crate) struct MethodView {
    pub name: String,
    /// `preset`, or `own` (with the preset it started from).
    pub kind: String,
    pub description: String,
    /// The definition as JSON: a preset's name, or the own method's resolved fields.
    pub definition: String,
}

pub(crate) fn method_view(m: &diaphane_renderer::StudyMethod) -> MethodView {
    use diaphane_renderer::StudyMethod;
    match m {
        StudyMethod::Preset(p) => MethodView {
            name: p.name().into(),
            kind: "preset (the thesis's)".into(),
            description: String::new(),
            definition: format!("{:?}", p.name()),
        },
        StudyMethod::Own(o) => {
            let mut fields = serde_json::to_value(o).unwrap_or_default();
            if let Some(f) = fields.as_object_mut() {
                f.remove("name");
                f.remove("description");
                f.remove("from");
            }
            MethodView {
                name: o.name.clone(),
                kind: match o.from {
                    Some(p) => format!("own, from {}", p.name()),
                    None => "own".into(),
                },
                description: o.description.clone(),
                definition: serde_json::to_string_pretty(&fields).unwrap_or_default(),
            }
        }
    }
}

/// A problem a participant's page reported, as the monitor lists it.
pub struct ProblemView {
    pub(crate) created_at: String,
    pub(crate) reference: String,
    pub(crate) kind: String,
    pub(crate) participant: String,
    pub(crate) trial_key: String,
    pub(crate) detail: String,
}

/// How many of a study's problem reports the monitor lists.
pub(crate) const PROBLEMS_SHOWN: i64 = 50;

/// The variables each part records (thesis fig. 5.5), as `trials.csv` names them.
pub(crate) fn part_variables(part: Part) -> &'static str {
    match part {
        Part::Shape => {
            "time_ms, angle_error_deg, tilt_error_deg, slant_error_deg, abs_tilt_error_deg, abs_slant_error_deg, model, method"
        }
        Part::Depth => "time_ms, depth_error, model, method",
        Part::Text => "time_ms, text_error, model, method",
    }
}

pub async fn overview(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    overview_page(&state, &a, None).await
}

/// The study's page; with `edited`, the settings form shows what was sent and why it
/// could not be saved.
pub(crate) async fn overview_page(
    state: &Arc<AppState>,
    a: &Access,
    edited: Option<(SettingsValues, (&'static str, String))>,
) -> PageResult {
    overview_page_with(state, a, edited, None).await
}

pub(crate) async fn overview_page_with(
    state: &Arc<AppState>,
    a: &Access,
    edited: Option<(SettingsValues, (&'static str, String))>,
    members_problem: Option<MembersProblem>,
) -> PageResult {
    let study = a.study()?;
    let p = &study.package;
    let models = test_models(p);
    let methods: Vec<String> = p.methods.iter().map(|m| m.name().to_string()).collect();
    let now = unix_now();
    let counts = state.store.cell_counts(&study.slug, now).await?;
    let squares = latin_rows(p).map_err(internal)?;
    let rows = squares
        .iter()
        .enumerate()
        .map(|(i, r)| RowView {
            number: i + 1,
            order: r
                .iter()
                .filter_map(|&k| models.get(k).map(String::as_str))
                .collect::<Vec<_>>()
                .join(" → "),
            cells: counts.get(i).cloned().unwrap_or_default(),
        })
        .collect();
    let first = plan(p, 0, 0).map_err(internal)?;
    let parts = [Part::Shape, Part::Depth, Part::Text]
        .into_iter()
        .map(|part| PartView {
            name: part.as_str(),
            variables: part_variables(part),
            trials: first
                .iter()
                .filter(|t| t.part == part && !t.practice && !t.attention_check)
                .count(),
            checks: first.iter().filter(|t| t.part == part && t.attention_check).count(),
            practice: first.iter().filter(|t| t.part == part && t.practice).count(),
        })
        .collect();
    let mut planned: HashMap<(i64, i64), usize> = HashMap::new();
    let mut participants = Vec::new();
    let list = state.store.participants_overview(study.id, now).await?;
    let mut counts_by_activity: Vec<(&'static str, usize)> =
        ["started", "in progress", "abandoned", "finished", "excluded", "pilot"]
            .into_iter()
            .map(|k| (k, 0))
            .collect();
    for r in list {
        let total = match planned.get(&(r.row, r.method)) {
            Some(n) => *n,
            None => {
                let n = plan(p, r.row as usize, r.method as usize).map(|v| v.len()).unwrap_or(0);
                planned.insert((r.row, r.method), n);
                n
            }
        };
        let counted_as = if r.pilot { "pilot" } else { r.activity };
        if let Some(c) = counts_by_activity.iter_mut().find(|(k, _)| *k == counted_as) {
            c.1 += 1;
        }
        participants.push(ParticipantView {
            id: r.id,
            external_id: r.external_id.unwrap_or_default(),
            row: r.row + 1,
            method: methods.get(r.method as usize).map_or("?", String::as_str).to_string(),
            activity: r.activity,
            age: r.age.map(|a| a.to_string()).unwrap_or_default(),
            gender: r.gender.unwrap_or_default(),
            progress: format!("{} / {total}", r.answered),
            last_seen: shown_utc(&rfc3339(r.last_seen)),
            started: shown_utc(&r.created_at),
            duration: parse_rfc3339(&r.created_at)
                .map(|from| {
                    let to = r.finished_at.as_deref().and_then(parse_rfc3339).unwrap_or(r.last_seen);
                    human_duration(to - from)
                })
                .unwrap_or_default(),
            excluded: r.state == ParticipantState::Excluded,
            exclusion_reason: r.exclusion_reason.unwrap_or_default(),
            pilot: r.pilot,
            withdrawn: r.withdrawn,
        });
    }
    let mut members: Vec<(String, &'static str)> = state
        .store
        .members(study.id)
        .await?
        .into_iter()
        .map(|(e, r)| (e.email, r.as_str()))
        .collect();
    // Administrators may do everything an owner may on every study: shown, so that no
    // study looks ownerless and nobody's access is a surprise.
    for e in state.store.experimenters().await? {
        if e.is_admin {
            match members.iter_mut().find(|(m, _)| *m == e.email) {
                Some(m) => m.1 = "administrator (and member)",
                None => members.push((e.email, "administrator (every study)")),
            }
        }
    }
    let pilot_cells = squares
        .iter()
        .enumerate()
        .flat_map(|(i, r)| {
            let order = r
                .iter()
                .filter_map(|&k| models.get(k).map(String::as_str))
                .collect::<Vec<_>>()
                .join(" → ");
            methods
                .iter()
                .enumerate()
                .map(move |(j, m)| (format!("{}-{}", i + 1, j + 1), format!("row {} ({order}) · {m}", i + 1)))
        })
        .collect();
    let pilots = participants.iter().filter(|p| p.pilot).count();
    let estimate = state.estimate(study).await?;
    html(OverviewPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        owner: a.is_owner(),
        slug: &study.slug,
        title: &study.title,
        status: study.status.as_str(),
        form: match &edited {
            Some((values, _)) => values.clone(),
            None => SettingsValues::of(study),
        },
        settings_problem: edited.map(|(_, problem)| problem),
        members_problem,
        problems: state
            .store
            .recent_problems(study.id, PROBLEMS_SHOWN)
            .await?
            .into_iter()
            .map(|x| ProblemView {
                created_at: shown_utc(&x.created_at),
                reference: x.reference,
                kind: x.kind,
                participant: x.participant_id.map(|id| id.to_string()).unwrap_or_default(),
                trial_key: x.trial_key,
                detail: x.detail,
            })
            .collect(),
        now: shown_utc(&rfc3339(now)),
        models,
        definitions: p.methods.iter().map(method_view).collect(),
        methods,
        rows,
        parts,
        can_delete: study.status == StudyStatus::Draft && participants.iter().all(|p| p.pilot),
        participants,
        pilot_cells,
        pilots,
        estimate,
        language: study.language(),
        retention: retention_words(study),
        tombstones: state.store.tombstones(study.id).await?,
        counts: counts_by_activity,
        members,
    })
}

/// What retention does for this study, in words: when it will erase the identifiers,
/// or when it did.
pub(crate) fn retention_words(study: &crate::store::Study) -> String {
    match (&study.identifiers_erased_at, study.retention_days, &study.closed_at) {
        (Some(at), _, _) => format!("identifiers were erased at {} UTC (retention)", shown_utc(at)),
        (None, None, _) => "none: identifiers are kept until erased by hand".into(),
        (None, Some(d), None) => format!("identifiers are erased {d} days after the study closes"),
        (None, Some(d), Some(closed)) => match crate::store::parse_rfc3339(closed) {
            Some(t) => format!(
                "identifiers are erased {d} days after the study closed, at {} UTC",
                shown_utc(&rfc3339(t + d * 86_400))
            ),
            None => format!("identifiers are erased {d} days after the study closes"),
        },
    }
}
