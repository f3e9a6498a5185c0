//! A study's data quality: who took it on what screen, attention checks, hidden pages,
//! and the study's exclusion rules — previewed (who each rule would exclude, and why)
//! before they are applied. Excluding is never deleting: the data stay, with the reason.

use std::collections::BTreeMap;
use std::sync::Arc;

use askama::Template;
use axum::Extension;
use axum::extract::{Form, Query, State};
use serde::Deserialize;

use super::{Access, HtmlError, PageResult, html, see_other};
use crate::http::{ApiError, AppState};
use crate::store::{Experimenter, StudyQuality, StudySettings};
use diaphane_study::quality::{ExclusionRules, Rule, median};

fn invalid(e: impl std::fmt::Display) -> HtmlError {
    HtmlError(ApiError::Invalid(e.to_string()))
}

/// The rules as the page's form has them (every field text; empty: the rule is off).
#[derive(Clone, Debug, Default, Deserialize)]
pub struct RulesForm {
    #[serde(default)]
    failed_checks_at_least: String,
    #[serde(default)]
    median_time_below_ms: String,
    #[serde(default)]
    hidden_above_ms: String,
    #[serde(default)]
    screen_below_minimum: Option<String>,
    /// A GET with `try=1` previews these rules without saving them.
    #[serde(default, rename = "try")]
    trying: Option<String>,
}

impl RulesForm {
    fn rules(&self) -> Result<ExclusionRules, HtmlError> {
        let number = |name: &str, v: &str| -> Result<Option<f64>, HtmlError> {
            let v = v.trim();
            if v.is_empty() {
                return Ok(None);
            }
            v.parse::<f64>()
                .map(Some)
                .map_err(|_| invalid(format!("{name} must be a number of milliseconds, got {v:?}")))
        };
        let k = self.failed_checks_at_least.trim();
        let rules =
            ExclusionRules {
                failed_checks_at_least: if k.is_empty() {
                    None
                } else {
                    Some(k.parse().map_err(|_| {
                        invalid(format!("the failed attention checks must be a whole number, got {k:?}"))
                    })?)
                },
                median_time_below_ms: number("the median time floor", &self.median_time_below_ms)?,
                hidden_above_ms: number("the hidden time ceiling", &self.hidden_above_ms)?,
                screen_below_minimum: self.screen_below_minimum.is_some(),
            };
        rules.check().map_err(invalid)?;
        Ok(rules)
    }

    fn of(rules: &ExclusionRules) -> RulesForm {
        let ms = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
        RulesForm {
            failed_checks_at_least: rules.failed_checks_at_least.map(|k| k.to_string()).unwrap_or_default(),
            median_time_below_ms: ms(rules.median_time_below_ms),
            hidden_above_ms: ms(rules.hidden_above_ms),
            screen_below_minimum: rules.screen_below_minimum.then(|| "1".into()),
            trying: None,
        }
    }
}

struct Row {
    id: i64,
    external_id: String,
    method: String,
    state: String,
    exclusion_reason: String,
    checks: String,
    median_ms: String,
    hidden_ms: String,
    focus_losses: u32,
    timing_invalid: u32,
    fullscreen_exits: u32,
    screen: String,
    viewport: String,
    dpr: String,
    pointer: String,
    device_changes: u32,
    /// What the rules shown would do: their reasons (empty: nothing).
    would: String,
}

#[derive(Template)]
#[template(path = "admin/quality.html")]
struct QualityPage<'a> {
    me: &'a Experimenter,
    csrf: &'a str,
    owner: bool,
    slug: &'a str,
    title: &'a str,
    min_screen: [i64; 2],
    form: RulesForm,
    /// The rules shown are not the study's saved ones (a preview of a change).
    trying: bool,
    saved_rules: Vec<String>,
    shown_rules: Vec<String>,
    per_rule: Vec<(&'static str, usize)>,
    would_exclude_new: usize,
    /// "1 participant", "3 participants".
    would_exclude_text: String,
    paragraph: Vec<String>,
    rows: Vec<Row>,
    /// Participants who withdrew keeping their answers (left out by a fixed rule), and
    /// those erased (tombstones).
    withdrawn_kept: i64,
    erased: usize,
}

fn range_text(mut v: Vec<f64>, unit: &str, digits: usize) -> String {
    if v.is_empty() {
        return "not recorded".into();
    }
    let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let m = median(&mut v).unwrap_or(lo);
    format!(
        "median {m:.digits$}{unit} (range {lo:.digits$}–{hi:.digits$}{unit}, n = {})",
        v.len()
    )
}

/// The data-quality paragraph of a methods section, from the study's records.
fn paragraph(q: &StudyQuality, min_screen: [i64; 2]) -> Vec<String> {
    let ps = &q.participants;
    let n = ps.len();
    let finished = ps.iter().filter(|p| p.state == "finished").count();
    let excluded: Vec<_> = ps.iter().filter(|p| p.state == "excluded").collect();
    // Reasons the rules wrote are counted per rule (their numbers differ per person);
    // an experimenter's own reasons by their text.
    let (mut by_rule, mut by_rules, mut by_text) = (BTreeMap::new(), 0, BTreeMap::new());
    for p in &excluded {
        let reason = p.exclusion_reason.clone().unwrap_or_default();
        match ExclusionRules::rules_in_reason(&reason) {
            Some(rules) => {
                by_rules += 1;
                for r in rules {
                    *by_rule.entry(r).or_insert(0usize) += 1;
                }
            }
            None => *by_text.entry(reason).or_insert(0usize) += 1,
        }
    }
    let mut reasons = Vec::new();
    if by_rules > 0 {
        reasons.push(format!(
            "{by_rules} by the exclusion rules ({})",
            by_rule
                .iter()
                .map(|(r, k)| format!("{}: {k}", Rule::name(*r)))
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    reasons.extend(by_text.iter().map(|(r, k)| format!("{k} × “{r}”")));
    let plural = |k: usize, one: &str, many: &str| {
        if k == 1 {
            format!("{k} {one}")
        } else {
            format!("{k} {many}")
        }
    };
    let mut out = vec![format!(
        "{} (consented); {finished} finished; {} excluded{}.",
        plural(n, "participant joined", "participants joined"),
        plural(excluded.len(), "was", "were"),
        if reasons.is_empty() {
            String::new()
        } else {
            format!(": {}", reasons.join("; "))
        }
    )];
    // A methods section reports who was kept against the rules, not only who was not.
    let restored: std::collections::BTreeSet<String> = ps
        .iter()
        .filter(|p| p.kept_despite_rules && p.state != "excluded")
        .map(|p| p.id.to_string())
        .collect();
    let kept = q.preview.left_out_and_kept(|who| restored.contains(who)).1.len();
    if kept > 0 {
        out[0].push_str(&format!(
            " {} named by the exclusion rules {} kept in by an experimenter's decision.",
            kept,
            if kept == 1 { "was" } else { "were" }
        ));
    }
    let devices: Vec<_> = ps.iter().filter_map(|p| p.device.as_ref()).collect();
    if !devices.is_empty() {
        let pointers = |kind: &str| devices.iter().filter(|d| d.pointer == kind).count();
        let unknown = pointers("unknown");
        out.push(format!(
            "Screens (CSS pixels, at consent): width {}, height {}; device pixel ratio {}; of {}, {} used touch \
             and {} a mouse or other fine pointer{}. The study asked for at least {} × {} pixels.",
            range_text(devices.iter().map(|d| f64::from(d.screen_width)).collect(), " px", 0),
            range_text(devices.iter().map(|d| f64::from(d.screen_height)).collect(), " px", 0),
            range_text(devices.iter().map(|d| d.device_pixel_ratio).collect(), "", 2),
            devices.len(),
            pointers("touch"),
            pointers("mouse") + pointers("pen"),
            if unknown > 0 {
                format!("; {unknown} reported no pointing device")
            } else {
                String::new()
            },
            min_screen[0],
            min_screen[1],
        ));
    }
    out.push(if q.stimulus_css_px.is_empty() {
        "The stimuli's displayed width was not recorded (no counted trial reports one).".to_string()
    } else {
        format!(
            "Stimuli were displayed at a width of {} (CSS pixels, over every counted trial).",
            range_text(q.stimulus_css_px.clone(), " px", 0)
        )
    });
    let checks: u32 = ps.iter().map(|p| p.signals.checks).sum();
    if checks > 0 {
        let failing = ps.iter().filter(|p| p.signals.failed_checks > 0).count();
        let failed: u32 = ps.iter().map(|p| p.signals.failed_checks).sum();
        out.push(format!(
            "Attention checks: {checks} answered, {failed} failed; {failing} of {n} participants failed at least one \
             (a shape check is failed more than {}° from the instructed orientation, a depth check by the other \
             label).",
            diaphane_study::quality::ATTENTION_MAX_ANGLE_DEG
        ));
    }
    let invalid: u32 = ps.iter().map(|p| p.signals.timing_invalid).sum();
    let hidden: usize = ps.iter().filter(|p| p.signals.focus_losses > 0).count();
    out.push(format!(
        "{} the page (hidden or unfocused) during a stimulus at least once; {} marked invalid for it (hidden ≥ {} ms) \
         and left out of the time statistics.",
        plural(hidden, "participant left", "participants left"),
        plural(invalid as usize, "trial time was", "trial times were"),
        diaphane_study::quality::TIMING_INVALID_HIDDEN_MS
    ));
    out
}

async fn render_page(state: &AppState, a: &Access, form: RulesForm, trying: bool) -> PageResult {
    let study = a.study()?;
    let shown = if trying {
        form.rules()?
    } else {
        study.exclusion_rules.clone()
    };
    let q = state.store.study_quality(study, &shown).await?;
    let would: BTreeMap<String, String> = q
        .preview
        .excluded
        .iter()
        .map(|(who, hits)| (who.clone(), ExclusionRules::reason(hits)))
        .collect();
    let would_exclude_new = q
        .participants
        .iter()
        .filter(|p| p.applies_now() && would.contains_key(&p.id.to_string()))
        .count();
    let rows = q
        .participants
        .iter()
        .map(|p| {
            let s = &p.signals;
            let d = p.device.as_ref();
            Row {
                id: p.id,
                external_id: p.external_id.clone().unwrap_or_default(),
                method: p.method.clone(),
                state: p.state.clone(),
                exclusion_reason: p.exclusion_reason.clone().unwrap_or_default(),
                checks: if s.checks == 0 {
                    "—".into()
                } else {
                    format!("{} of {} failed", s.failed_checks, s.checks)
                },
                median_ms: s
                    .median_time_ms
                    .map(|m| format!("{m:.0}"))
                    .unwrap_or_else(|| "—".into()),
                hidden_ms: format!("{:.0}", s.hidden_ms),
                focus_losses: s.focus_losses,
                timing_invalid: s.timing_invalid,
                fullscreen_exits: s.fullscreen_exits,
                screen: d
                    .map(|d| format!("{} × {}", d.screen_width, d.screen_height))
                    .unwrap_or_default(),
                viewport: d
                    .map(|d| format!("{} × {}", d.viewport_width, d.viewport_height))
                    .unwrap_or_default(),
                dpr: d.map(|d| format!("{}", d.device_pixel_ratio)).unwrap_or_default(),
                pointer: d.map(|d| d.pointer.clone()).unwrap_or_default(),
                device_changes: p.device_changes,
                would: match would.get(&p.id.to_string()) {
                    None => String::new(),
                    Some(reason) if p.kept_despite_rules => format!("{reason} — kept: restored by an experimenter"),
                    Some(reason) if p.taking_part => format!("{reason} — not applied while they take part"),
                    Some(reason) => reason.clone(),
                },
            }
        })
        .collect();
    let page = QualityPage {
        me: &a.session.experimenter,
        csrf: &a.session.csrf_token,
        owner: a.is_owner(),
        slug: &study.slug,
        title: &study.title,
        min_screen: study.min_screen,
        form: if trying {
            form
        } else {
            RulesForm::of(&study.exclusion_rules)
        },
        trying,
        saved_rules: study.exclusion_rules.describe(),
        shown_rules: shown.describe(),
        per_rule: q.preview.per_rule.iter().map(|(r, k)| (Rule::name(*r), *k)).collect(),
        would_exclude_text: match q.preview.excluded.len() {
            1 => "1 participant".into(),
            k => format!("{k} participants"),
        },
        would_exclude_new,
        paragraph: paragraph(&q, study.min_screen),
        rows,
        withdrawn_kept: state.store.withdrawn_kept(study.id).await?,
        erased: state.store.tombstones(study.id).await?.len(),
    };
    html(page)
}

/// `GET …/quality`: the study's rules applied to everyone, or (`try=1`) the rules of
/// the form, previewed without saving.
pub async fn page(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Query(form): Query<RulesForm>,
) -> PageResult {
    let trying = form.trying.as_deref() == Some("1");
    render_page(&state, &a, form, trying).await
}

/// `POST …/quality/rules`: saves the rules (nobody is excluded by saving them).
pub async fn save_rules(
    State(state): State<Arc<AppState>>,
    Extension(a): Extension<Access>,
    Form(form): Form<RulesForm>,
) -> PageResult {
    let study = a.study()?;
    let rules = form.rules()?;
    state
        .store
        .update_settings(
            &study.slug,
            &StudySettings {
                exclusion_rules: Some(rules),
                ..StudySettings::default()
            },
        )
        .await?;
    Ok(see_other(&format!("/admin/studies/{}/quality", study.slug)))
}

/// `POST …/quality/apply`: excludes everyone the saved rules name, with their reason.
pub async fn apply(State(state): State<Arc<AppState>>, Extension(a): Extension<Access>) -> PageResult {
    let study = a.study()?;
    if study.exclusion_rules.is_empty() {
        return Err(invalid("the study has no exclusion rules to apply: save some first"));
    }
    let n = state.store.apply_exclusion_rules(study).await?;
    tracing::info!(study = %study.slug, excluded = n, "exclusion rules applied");
    Ok(see_other(&format!(
        "/admin/studies/{}/quality#participants",
        study.slug
    )))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::ParticipantQuality;
    use diaphane_study::quality::{DeviceRecord, ParticipantSignals};

    fn person(id: i64, state: &str, reason: Option<&str>, pointer: Option<&str>) -> ParticipantQuality {
        ParticipantQuality {
            id,
            external_id: None,
            method: "classic".into(),
            state: state.into(),
            taking_part: false,
            exclusion_reason: reason.map(Into::into),
            device: pointer.map(|pointer| DeviceRecord {
                screen_width: 1280,
                screen_height: 800,
                viewport_width: 1280,
                viewport_height: 700,
                device_pixel_ratio: 1.0,
                user_agent: "Test".into(),
                pointer: pointer.into(),
                stimulus_css_px: None,
                stimulus_device_px: None,
            }),
            device_changes: 0,
            kept_despite_rules: false,
            signals: ParticipantSignals::default(),
        }
    }

    #[test]
    fn the_paragraph_counts_rule_exclusions_per_rule_and_own_reasons_by_text() {
        let fast = "exclusion rule: median trial time 312 ms (rule: below 800 ms)";
        let fast_and_hidden = "exclusion rule: median trial time 95 ms (rule: below 800 ms); \
                               page hidden or unfocused for 71000 ms during stimuli (rule: above 60000 ms)";
        let q = StudyQuality {
            participants: vec![
                person(1, "excluded", Some(fast), Some("mouse")),
                person(2, "excluded", Some(fast_and_hidden), Some("touch")),
                person(3, "excluded", Some("asked to be removed"), Some("unknown")),
                person(4, "excluded", Some("asked to be removed"), None),
                person(5, "finished", None, Some("pen")),
            ],
            stimulus_css_px: vec![],
            preview: Default::default(),
        };
        let p = paragraph(&q, [1024, 700]);
        assert_eq!(
            p[0],
            "5 participants joined (consented); 1 finished; 4 were excluded: 2 by the exclusion rules \
             (median trial time too short: 2, page hidden too long: 1); 2 × “asked to be removed”."
        );
        assert!(
            p[1].contains("of 4, 1 used touch and 2 a mouse or other fine pointer; 1 reported no pointing device."),
            "{}",
            p[1]
        );
        // One the rules name, restored by an experimenter: reported as kept.
        let mut q = q;
        q.participants[4].kept_despite_rules = true;
        q.preview.excluded = vec![("5".into(), vec![])];
        let p = paragraph(&q, [1024, 700]);
        assert!(
            p[0].ends_with(
                "“asked to be removed”. 1 named by the exclusion rules was kept in by an experimenter's decision."
            ),
            "{}",
            p[0]
        );
    }
}
