//! Data quality in online studies: what the page records about the participant's
//! device and attention ([`DeviceRecord`], [`TrialSignals`]), how attention checks are
//! passed or failed ([`attention_failed`]), and the study's exclusion rules
//! ([`ExclusionRules`]) applied to per-participant signals ([`ParticipantSignals`]).
//! The study server evaluates them from its database, `diaphane analyze` from a CSV;
//! both through [`QualityAccumulator`] and [`ExclusionRules::evaluate`], so both name
//! the same participants.

use std::collections::{BTreeMap, BTreeSet};

use serde::{Deserialize, Serialize};

use crate::part::Part;
use crate::scoring::TrialScores;

mod from_csv;

pub use from_csv::*;

/// A shape attention check ("set the gauge to point straight at you") is failed when
/// the gauge is set further than this from the viewer direction. The gauge starts 20–60°
/// off it, and a face-on disk is a full circle: an attentive participant lands well
/// inside this, a click-through does not.
pub const ATTENTION_MAX_ANGLE_DEG: f64 = 20.0;

/// A trial's completion time is invalid when the page was hidden or unfocused for at
/// least this long while its stimulus was shown (a shorter blur, such as a notification
/// taking the focus for a moment, leaves the time as measured, and is still recorded).
pub const TIMING_INVALID_HIDDEN_MS: f64 = 250.0;

/// Longest user agent kept (longer ones are cut: a header is no place for an essay).
pub const MAX_USER_AGENT_CHARS: usize = 512;
/// Largest screen or viewport side accepted, in CSS pixels.
pub const MAX_SIDE_PX: u32 = 100_000;
/// Largest device pixel ratio accepted.
pub const MAX_DEVICE_PIXEL_RATIO: f64 = 16.0;

/// What the participant's device is, as the page sees it: at consent, and again with
/// any trial at which one of these values had changed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DeviceRecord {
    /// `screen.width` × `screen.height`, CSS pixels.
    pub screen_width: u32,
    pub screen_height: u32,
    /// The layout viewport (`documentElement.clientWidth` × `clientHeight`), CSS pixels.
    pub viewport_width: u32,
    pub viewport_height: u32,
    /// `devicePixelRatio`: device pixels per CSS pixel (browser zoom changes it).
    pub device_pixel_ratio: f64,
    pub user_agent: String,
    /// The primary pointer: `mouse`, `touch`, `pen` or `unknown`. The study page sends
    /// `touch` (coarse), `mouse` (fine) or `unknown` (none); `pen` is accepted from other
    /// clients and counted with the fine pointers.
    pub pointer: String,
    /// The stimulus's displayed width, CSS and device pixels (absent at consent, before
    /// any stimulus was shown).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stimulus_css_px: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stimulus_device_px: Option<f64>,
}

/// A device record or trial signal that cannot be stored, and why.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct BadSignal(pub String);

/// The pointers a device record may name.
pub const POINTERS: [&str; 4] = ["mouse", "touch", "pen", "unknown"];

fn check_px(name: &str, v: Option<f64>) -> Result<(), BadSignal> {
    match v {
        Some(x) if !(x.is_finite() && x > 0.0 && x <= f64::from(MAX_SIDE_PX)) => Err(BadSignal(format!(
            "{name} must be a positive number of pixels up to {MAX_SIDE_PX}, got {x}"
        ))),
        _ => Ok(()),
    }
}

impl DeviceRecord {
    /// Checks every value's range; cuts an overlong user agent (it is kept for the
    /// record, not parsed).
    pub fn checked(mut self) -> Result<DeviceRecord, BadSignal> {
        for (name, v) in [
            ("screen_width", self.screen_width),
            ("screen_height", self.screen_height),
            ("viewport_width", self.viewport_width),
            ("viewport_height", self.viewport_height),
        ] {
            if v == 0 || v > MAX_SIDE_PX {
                return Err(BadSignal(format!("{name} must be 1–{MAX_SIDE_PX} pixels, got {v}")));
            }
        }
        let r = self.device_pixel_ratio;
        if !(r.is_finite() && r > 0.0 && r <= MAX_DEVICE_PIXEL_RATIO) {
            return Err(BadSignal(format!(
                "device_pixel_ratio must be in (0, {MAX_DEVICE_PIXEL_RATIO}], got {r}"
            )));
        }
        if !POINTERS.contains(&self.pointer.as_str()) {
            return Err(BadSignal(format!(
                "pointer must be one of {}, got {:?}",
                POINTERS.join(", "),
                self.pointer
            )));
        }
        if self.user_agent.chars().any(|c| c == '\0') {
            return Err(BadSignal("user_agent must not contain NUL".into()));
        }
        if self.user_agent.chars().count() > MAX_USER_AGENT_CHARS {
            self.user_agent = self.user_agent.chars().take(MAX_USER_AGENT_CHARS).collect();
        }
        check_px("stimulus_css_px", self.stimulus_css_px)?;
        check_px("stimulus_device_px", self.stimulus_device_px)?;
        Ok(self)
    }
}

/// What the page measured while one trial's stimulus was shown, beside the answer.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialSignals {
    /// The stimulus's displayed width, CSS and device pixels.
    #[serde(default)]
    pub stimulus_css_px: Option<f64>,
    #[serde(default)]
    pub stimulus_device_px: Option<f64>,
    /// Milliseconds the page was hidden or without focus while the stimulus was shown.
    #[serde(default)]
    pub hidden_ms: Option<f64>,
    /// How often the page was hidden or lost the focus then.
    #[serde(default)]
    pub focus_losses: Option<u32>,
    /// How often fullscreen was left then (studies that ask for it).
    #[serde(default)]
    pub fullscreen_exits: Option<u32>,
    /// Milliseconds the page's outage banner was up while the stimulus was shown (the
    /// study server could not be reached): the participant was reading a warning.
    #[serde(default)]
    pub outage_ms: Option<f64>,
    /// How often the stimulus's displayed size changed while it was shown (a resize, a
    /// rotation): the picture was not on screen as painted for the whole time.
    #[serde(default)]
    pub resizes: Option<u32>,
}

/// The shortest trial time that can be a person looking and answering (ms): a simple
/// reaction to a flash takes about 150 ms, choosing between two labels more; below 50 ms
/// a time is a script's, a double event or a broken clock.
pub const MIN_PLAUSIBLE_TIME_MS: f64 = 50.0;
/// The longest trial time that is still one look at one stimulus (ms): half an hour.
/// Longer, the participant was doing something else (the page's hidden time catches most
/// of that; this catches a device that slept).
pub const MAX_PLAUSIBLE_TIME_MS: f64 = 1_800_000.0;

/// Whether a trial's time can be a person's: within [`MIN_PLAUSIBLE_TIME_MS`] and
/// [`MAX_PLAUSIBLE_TIME_MS`] (a NaN is not).
pub fn plausible_time_ms(time_ms: f64) -> bool {
    (MIN_PLAUSIBLE_TIME_MS..=MAX_PLAUSIBLE_TIME_MS).contains(&time_ms)
}

/// Why a trial's time is left out of the time statistics: each reason that applies, in
/// this order, stored comma-separated in `timing_invalid_reason`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TimingInvalid {
    /// Hidden or unfocused for at least [`TIMING_INVALID_HIDDEN_MS`].
    Hidden,
    /// The outage banner was up while the stimulus was shown.
    Outage,
    /// The stimulus was resized or the phone rotated while it was shown.
    Resize,
    /// The time itself cannot be a person's ([`plausible_time_ms`]).
    Implausible,
}

impl TimingInvalid {
    pub fn as_str(self) -> &'static str {
        match self {
            TimingInvalid::Hidden => "hidden",
            TimingInvalid::Outage => "outage",
            TimingInvalid::Resize => "resize",
            TimingInvalid::Implausible => "implausible",
        }
    }
}

/// Most focus losses or fullscreen exits one trial may report.
pub const MAX_EVENTS_PER_TRIAL: u32 = 100_000;

impl TrialSignals {
    pub fn check(&self) -> Result<(), BadSignal> {
        check_px("stimulus_css_px", self.stimulus_css_px)?;
        check_px("stimulus_device_px", self.stimulus_device_px)?;
        if let Some(h) = self.hidden_ms
            && !(h.is_finite() && (0.0..=MAX_HIDDEN_MS).contains(&h))
        {
            return Err(BadSignal(format!(
                "hidden_ms must be 0–{MAX_HIDDEN_MS} milliseconds, got {h}"
            )));
        }
        if let Some(o) = self.outage_ms
            && !(o.is_finite() && (0.0..=MAX_HIDDEN_MS).contains(&o))
        {
            return Err(BadSignal(format!(
                "outage_ms must be 0–{MAX_HIDDEN_MS} milliseconds, got {o}"
            )));
        }
        for (name, v) in [
            ("focus_losses", self.focus_losses),
            ("fullscreen_exits", self.fullscreen_exits),
            ("resizes", self.resizes),
        ] {
            if v.is_some_and(|v| v > MAX_EVENTS_PER_TRIAL) {
                return Err(BadSignal(format!("{name} must be at most {MAX_EVENTS_PER_TRIAL}")));
            }
        }
        if self.hidden_ms.is_some_and(|h| h > 0.0) && self.focus_losses == Some(0) {
            return Err(BadSignal("hidden_ms > 0 needs at least one focus loss".into()));
        }
        Ok(())
    }

    /// Whether the trial's time is spoilt ([`TimingInvalid`]); `None` when the page
    /// reported nothing it could be judged by.
    pub fn timing_invalid(&self) -> Option<bool> {
        if self.hidden_ms.is_none() && self.outage_ms.is_none() && self.resizes.is_none() {
            return None;
        }
        Some(!self.timing_invalid_reasons().is_empty())
    }

    /// Every reason the trial's time is spoilt, in [`TimingInvalid`]'s order.
    pub fn timing_invalid_reasons(&self) -> Vec<TimingInvalid> {
        let mut out = Vec::new();
        if self.hidden_ms.is_some_and(|h| h >= TIMING_INVALID_HIDDEN_MS) {
            out.push(TimingInvalid::Hidden);
        }
        if self.outage_ms.is_some_and(|o| o > 0.0) {
            out.push(TimingInvalid::Outage);
        }
        if self.resizes.is_some_and(|r| r > 0) {
            out.push(TimingInvalid::Resize);
        }
        out
    }

    /// [`Self::timing_invalid_reasons`] as the column stores them (`None`: the time counts).
    pub fn timing_invalid_reason(&self) -> Option<String> {
        reason_column(&self.timing_invalid_reasons())
    }
}

/// Reasons as `timing_invalid_reason` stores them, comma-separated (`None`: none).
fn reason_column(r: &[TimingInvalid]) -> Option<String> {
    (!r.is_empty()).then(|| r.iter().map(|r| r.as_str()).collect::<Vec<_>>().join(","))
}

/// A stored trial's timing: whether its time is spoilt, and why. Always judged: the time
/// itself can be checked whatever the page reported.
pub fn trial_timing(time_ms: f64, signals: &TrialSignals) -> (Option<bool>, Option<String>) {
    let mut reasons = signals.timing_invalid_reasons();
    if !plausible_time_ms(time_ms) {
        reasons.push(TimingInvalid::Implausible);
    }
    (Some(!reasons.is_empty()), reason_column(&reasons))
}

impl TrialSignals {}

/// Longest hidden time one trial may report (a day, as for the trial's time).
pub const MAX_HIDDEN_MS: f64 = 86_400_000.0;

/// Whether an attention check was failed, from its scores: a shape check's gauge
/// further than [`ATTENTION_MAX_ANGLE_DEG`] from the viewer direction, a depth check's
/// wrong label. `None` for a part without checks, or scores without the value.
pub fn attention_failed(part: Part, scores: &TrialScores) -> Option<bool> {
    match part {
        Part::Shape => scores.angle_error_deg.map(|a| a > ATTENTION_MAX_ANGLE_DEG),
        Part::Depth => scores.depth_error.map(|e| e != 0),
        Part::Text => None,
    }
}

/// [`attention_failed`] from a trial's stored values (`angle_error_deg`, `depth_error`).
pub fn attention_failed_values(part: Part, angle_error_deg: Option<f64>, depth_error: Option<f64>) -> Option<bool> {
    match part {
        Part::Shape => angle_error_deg.map(|a| a > ATTENTION_MAX_ANGLE_DEG),
        Part::Depth => depth_error.map(|e| e != 0.0),
        Part::Text => None,
    }
}

/// A study's exclusion rules; each one that is set excludes the participants it names.
/// Stored with the study (JSON), applied in the dashboard, read by `diaphane analyze
/// --exclusion-rules`. Excluding is never deleting: the data stay, with the reason.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExclusionRules {
    /// Failed attention checks: excluded at this many or more.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub failed_checks_at_least: Option<u32>,
    /// Median completion time of the participant's counted trials: excluded below this
    /// (ms) — answering faster than anyone can look.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub median_time_below_ms: Option<f64>,
    /// Time the page was hidden or unfocused during stimuli, over the session: excluded
    /// above this (ms).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hidden_above_ms: Option<f64>,
    /// Excluded when the screen recorded at consent, or at any trial, was smaller than
    /// the study's minimum screen.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub screen_below_minimum: bool,
}

/// Most attention checks a rule may ask for.
pub const MAX_FAILED_CHECKS_RULE: u32 = 1000;

impl ExclusionRules {
    /// Parses and checks the rules' JSON (`{}`: no rule).
    pub fn from_json(text: &str) -> Result<ExclusionRules, BadSignal> {
        let rules: ExclusionRules =
            serde_json::from_str(text).map_err(|e| BadSignal(format!("the exclusion rules: {e}")))?;
        rules.check()?;
        Ok(rules)
    }

    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("rules serialise")
    }

    pub fn check(&self) -> Result<(), BadSignal> {
        if let Some(k) = self.failed_checks_at_least
            && !(1..=MAX_FAILED_CHECKS_RULE).contains(&k)
        {
            return Err(BadSignal(format!(
                "failed_checks_at_least must be 1–{MAX_FAILED_CHECKS_RULE}, got {k}"
            )));
        }
        for (name, v) in [
            ("median_time_below_ms", self.median_time_below_ms),
            ("hidden_above_ms", self.hidden_above_ms),
        ] {
            if let Some(x) = v
                && !(x.is_finite() && (0.0..=MAX_HIDDEN_MS).contains(&x))
            {
                return Err(BadSignal(format!("{name} must be 0–{MAX_HIDDEN_MS} ms, got {x}")));
            }
        }
        Ok(())
    }

    pub fn is_empty(&self) -> bool {
        *self == ExclusionRules::default()
    }

    /// The rules that exclude `p`, each with its reason; empty: `p` stays. `min_screen`
    /// is the study's minimum (either orientation).
    pub fn evaluate(&self, p: &ParticipantSignals, min_screen: [u32; 2]) -> Vec<RuleHit> {
        let mut hits = Vec::new();
        if let Some(k) = self.failed_checks_at_least
            && p.failed_checks >= k
        {
            hits.push(RuleHit {
                rule: Rule::FailedChecks,
                reason: format!(
                    "failed {} of {} attention checks (rule: {k} or more)",
                    p.failed_checks, p.checks
                ),
            });
        }
        if let (Some(floor), Some(median)) = (self.median_time_below_ms, p.median_time_ms)
            && median < floor
        {
            hits.push(RuleHit {
                rule: Rule::FastMedian,
                reason: format!("median trial time {median:.0} ms (rule: below {floor:.0} ms)"),
            });
        }
        if let Some(ceiling) = self.hidden_above_ms
            && p.hidden_ms > ceiling
        {
            hits.push(RuleHit {
                rule: Rule::Hidden,
                reason: format!(
                    "page hidden or unfocused for {:.0} ms during stimuli (rule: above {ceiling:.0} ms)",
                    p.hidden_ms
                ),
            });
        }
        if self.screen_below_minimum
            && let Some([w, h]) = p.smallest_screen
            && !fits(w, h, min_screen)
        {
            hits.push(RuleHit {
                rule: Rule::SmallScreen,
                reason: format!(
                    "screen {w} × {h} is smaller than the minimum {} × {} (rule: screen below the minimum)",
                    min_screen[0], min_screen[1]
                ),
            });
        }
        hits
    }

    /// One line per rule that is set, for the dashboard and `analyze`.
    pub fn describe(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(k) = self.failed_checks_at_least {
            out.push(format!("failed attention checks: {k} or more"));
        }
        if let Some(x) = self.median_time_below_ms {
            out.push(format!("median trial time below {x:.0} ms"));
        }
        if let Some(x) = self.hidden_above_ms {
            out.push(format!(
                "page hidden or unfocused during stimuli above {x:.0} ms in total"
            ));
        }
        if self.screen_below_minimum {
            out.push("screen smaller than the study's minimum".into());
        }
        out
    }

    /// The reason an experimenter's record shows for a participant these rules exclude.
    pub fn reason(hits: &[RuleHit]) -> String {
        let parts: Vec<&str> = hits.iter().map(|h| h.reason.as_str()).collect();
        format!("{RULES_REASON_PREFIX}{}", parts.join("; "))
    }

    /// The rules a stored exclusion reason names, when [`ExclusionRules::reason`] wrote
    /// it; `None` for an experimenter's own reason. A methods paragraph counts
    /// exclusions per rule with it, whatever the numbers in each reason.
    pub fn rules_in_reason(reason: &str) -> Option<Vec<Rule>> {
        let parts = reason.strip_prefix(RULES_REASON_PREFIX)?;
        let rules: Option<Vec<Rule>> = parts
            .split("; ")
            .map(|part| {
                Rule::ALL
                    .into_iter()
                    .find(|r| part.starts_with(r.reason_opening()) && part.contains(" (rule: ") && part.ends_with(')'))
            })
            .collect();
        rules.filter(|r| !r.is_empty())
    }
}

/// How a reason written by the rules begins (an experimenter's may not: the dashboard
/// and `analyze` tell the two apart by it).
pub const RULES_REASON_PREFIX: &str = "exclusion rule: ";

/// Whether a `w` × `h` screen holds `min`, in either orientation.
pub fn fits(w: u32, h: u32, min: [u32; 2]) -> bool {
    w.min(h) >= min[0].min(min[1]) && w.max(h) >= min[0].max(min[1])
}

/// Which rule excluded a participant.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Rule {
    FailedChecks,
    FastMedian,
    Hidden,
    SmallScreen,
}

impl Rule {
    pub const ALL: [Rule; 4] = [Rule::FailedChecks, Rule::FastMedian, Rule::Hidden, Rule::SmallScreen];

    pub fn name(self) -> &'static str {
        match self {
            Rule::FailedChecks => "failed attention checks",
            Rule::FastMedian => "median trial time too short",
            Rule::Hidden => "page hidden too long",
            Rule::SmallScreen => "screen below the minimum",
        }
    }

    /// How this rule's part of a reason begins ([`ExclusionRules::evaluate`] writes it; a
    /// test keeps the two in step).
    fn reason_opening(self) -> &'static str {
        match self {
            Rule::FailedChecks => "failed ",
            Rule::FastMedian => "median trial time ",
            Rule::Hidden => "page hidden or unfocused for ",
            Rule::SmallScreen => "screen ",
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RuleHit {
    pub rule: Rule,
    pub reason: String,
}

/// What the rules look at, per participant.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct ParticipantSignals {
    pub participant: String,
    /// Attention checks answered, and failed.
    pub checks: u32,
    pub failed_checks: u32,
    /// Counted trials (not practice, not checks), and their median time (those whose
    /// time is valid).
    pub trials: u32,
    pub median_time_ms: Option<f64>,
    /// Hidden or unfocused time during stimuli, over every trial (practice and checks
    /// included: attention is the participant's, whatever the trial), and the counted
    /// trials whose time it invalidated.
    pub hidden_ms: f64,
    pub focus_losses: u32,
    pub timing_invalid: u32,
    pub fullscreen_exits: u32,
    /// The smallest screen recorded (by its shorter side, then area).
    pub smallest_screen: Option<[u32; 2]>,
}

/// One trial as the rules see it.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrialQuality {
    pub practice: bool,
    pub attention_check: bool,
    /// For checks: whether it was failed.
    pub failed: Option<bool>,
    pub time_ms: f64,
    pub hidden_ms: Option<f64>,
    pub focus_losses: Option<u32>,
    pub timing_invalid: bool,
    pub fullscreen_exits: Option<u32>,
}

/// Gathers [`ParticipantSignals`] trial by trial (from the database or a CSV).
#[derive(Default)]
pub struct QualityAccumulator {
    by_participant: BTreeMap<String, (ParticipantSignals, Vec<f64>)>,
}

impl QualityAccumulator {
    pub fn new() -> Self {
        Self::default()
    }

    fn entry(&mut self, participant: &str) -> &mut (ParticipantSignals, Vec<f64>) {
        self.by_participant.entry(participant.to_string()).or_insert_with(|| {
            (
                ParticipantSignals {
                    participant: participant.to_string(),
                    ..ParticipantSignals::default()
                },
                Vec::new(),
            )
        })
    }

    /// A participant known before any trial (so that one without trials is listed).
    pub fn participant(&mut self, participant: &str) {
        self.entry(participant);
    }

    pub fn trial(&mut self, participant: &str, t: &TrialQuality) {
        let (s, times) = self.entry(participant);
        s.hidden_ms += t.hidden_ms.unwrap_or(0.0);
        s.focus_losses += t.focus_losses.unwrap_or(0);
        s.fullscreen_exits += t.fullscreen_exits.unwrap_or(0);
        if t.practice {
            return;
        }
        if t.attention_check {
            s.checks += 1;
            s.failed_checks += u32::from(t.failed == Some(true));
            return;
        }
        s.trials += 1;
        // Counted trials only: a practice or check time is in no statistic to leave out of.
        s.timing_invalid += u32::from(t.timing_invalid);
        if !t.timing_invalid && t.time_ms.is_finite() {
            times.push(t.time_ms);
        }
    }

    /// A screen recorded for the participant (at consent or with a trial).
    pub fn screen(&mut self, participant: &str, w: u32, h: u32) {
        let (s, _) = self.entry(participant);
        let smaller = |a: [u32; 2], b: [u32; 2]| {
            let key = |x: [u32; 2]| (x[0].min(x[1]), u64::from(x[0]) * u64::from(x[1]));
            if key(b) < key(a) { b } else { a }
        };
        s.smallest_screen = Some(s.smallest_screen.map_or([w, h], |a| smaller(a, [w, h])));
    }

    /// Every participant's signals, by participant.
    pub fn finish(self) -> Vec<ParticipantSignals> {
        self.by_participant
            .into_values()
            .map(|(mut s, mut times)| {
                s.median_time_ms = median(&mut times);
                s
            })
            .collect()
    }
}

/// The median (the mean of the middle two for an even count); `None` for none.
pub fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    Some(if n % 2 == 1 {
        v[n / 2]
    } else {
        (v[n / 2 - 1] + v[n / 2]) / 2.0
    })
}

/// The rules applied to every participant: who each rule names, and why.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Preview {
    /// Each participant the rules exclude, with every rule that names them.
    pub excluded: Vec<(String, Vec<RuleHit>)>,
    /// Per rule, how many participants it names (one may be named by several).
    pub per_rule: Vec<(Rule, usize)>,
    pub participants: usize,
}

impl Preview {
    /// The policy for a participant an experimenter restored against the rules: whom the
    /// rules name, split into those they leave out and those `kept` says stay in (the
    /// dashboard, its methods text and `diaphane analyze` all apply it), each in the
    /// preview's order.
    pub fn left_out_and_kept(&self, kept: impl Fn(&str) -> bool) -> (Vec<&str>, Vec<&str>) {
        self.excluded
            .iter()
            .map(|(who, _)| who.as_str())
            .partition(|who| !kept(who))
    }
}

pub fn preview(rules: &ExclusionRules, signals: &[ParticipantSignals], min_screen: [u32; 2]) -> Preview {
    let mut excluded = Vec::new();
    let mut counts: BTreeMap<Rule, usize> = BTreeMap::new();
    for p in signals {
        let hits = rules.evaluate(p, min_screen);
        for h in &hits {
            *counts.entry(h.rule).or_default() += 1;
        }
        if !hits.is_empty() {
            excluded.push((p.participant.clone(), hits));
        }
    }
    Preview {
        excluded,
        per_rule: Rule::ALL
            .iter()
            .map(|r| (*r, counts.get(r).copied().unwrap_or(0)))
            .collect(),
        participants: signals.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals(name: &str) -> ParticipantSignals {
        ParticipantSignals {
            participant: name.into(),
            ..ParticipantSignals::default()
        }
    }

    #[test]
    fn restored_participants_are_kept_and_the_rest_left_out() {
        let hit = |who: &str| (who.to_string(), vec![]);
        let p = Preview {
            excluded: vec![hit("3"), hit("1"), hit("2")],
            ..Preview::default()
        };
        assert_eq!(p.left_out_and_kept(|w| w == "1"), (vec!["3", "2"], vec!["1"]));
        assert_eq!(p.left_out_and_kept(|_| false), (vec!["3", "1", "2"], vec![]));
        assert_eq!(p.left_out_and_kept(|_| true), (vec![], vec!["3", "1", "2"]));
        assert_eq!(Preview::default().left_out_and_kept(|_| true), (vec![], vec![]));
    }

    #[test]
    fn each_rule_names_exactly_whom_it_says_at_its_edges() {
        let rules = ExclusionRules {
            failed_checks_at_least: Some(1),
            median_time_below_ms: Some(800.0),
            hidden_above_ms: Some(10_000.0),
            screen_below_minimum: true,
        };
        let min = [1024, 700];
        let mut ok = signals("ok");
        ok.checks = 2;
        ok.median_time_ms = Some(800.0); // at the floor: not below it
        ok.hidden_ms = 10_000.0; // at the ceiling: not above it
        ok.smallest_screen = Some([700, 1024]); // the minimum, rotated
        assert!(rules.evaluate(&ok, min).is_empty());
        let mut failed = ok.clone();
        failed.participant = "failed".into();
        failed.failed_checks = 1;
        assert_eq!(rules.evaluate(&failed, min)[0].rule, Rule::FailedChecks);
        let mut fast = ok.clone();
        fast.participant = "fast".into();
        fast.median_time_ms = Some(799.9);
        assert_eq!(rules.evaluate(&fast, min)[0].rule, Rule::FastMedian);
        let mut hidden = ok.clone();
        hidden.participant = "hidden".into();
        hidden.hidden_ms = 10_000.1;
        assert_eq!(rules.evaluate(&hidden, min)[0].rule, Rule::Hidden);
        let mut small = ok.clone();
        small.participant = "small".into();
        small.smallest_screen = Some([1023, 700]);
        assert_eq!(rules.evaluate(&small, min)[0].rule, Rule::SmallScreen);
        // Without data the rules that need it name nobody: no median, no screen.
        let mut none = signals("none");
        none.median_time_ms = None;
        assert!(rules.evaluate(&none, min).is_empty());
        // No rule set: nobody.
        assert!(ExclusionRules::default().evaluate(&failed, min).is_empty());
        let p = preview(&rules, &[ok, failed, fast, hidden, small, none], min);
        let names: Vec<&str> = p.excluded.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["failed", "fast", "hidden", "small"]);
        assert!(p.per_rule.iter().all(|(_, n)| *n == 1));
        assert!(ExclusionRules::reason(&p.excluded[0].1).starts_with("exclusion rule: failed 1 of 2"));
    }

    #[test]
    fn a_stored_reason_names_its_rules_and_an_experimenters_none() {
        let rules = ExclusionRules {
            failed_checks_at_least: Some(1),
            median_time_below_ms: Some(800.0),
            hidden_above_ms: Some(10_000.0),
            screen_below_minimum: true,
        };
        let mut everything = signals("x");
        (everything.checks, everything.failed_checks) = (2, 2);
        everything.median_time_ms = Some(12.0);
        everything.hidden_ms = 99_999.0;
        everything.smallest_screen = Some([320, 480]);
        let hits = rules.evaluate(&everything, [1024, 700]);
        assert_eq!(hits.len(), 4);
        assert_eq!(
            ExclusionRules::rules_in_reason(&ExclusionRules::reason(&hits)),
            Some(Rule::ALL.to_vec())
        );
        for h in &hits {
            assert_eq!(
                ExclusionRules::rules_in_reason(&ExclusionRules::reason(std::slice::from_ref(h))),
                Some(vec![h.rule]),
                "{}",
                h.reason
            );
        }
        for own in [
            "",
            "failed the attention question twice",
            "exclusion rule: ",
            "exclusion rule: I just did not like them",
            "exclusion rule: failed 1 of 2 attention checks (rule: 1 or more); and more",
            "exclusion rule: screen cracked (said so)",
            "exclusion rule: failed to follow instructions (email)",
        ] {
            assert_eq!(ExclusionRules::rules_in_reason(own), None, "{own:?}");
        }
    }

    #[test]
    fn rules_parse_strictly() {
        assert!(ExclusionRules::from_json("{}").unwrap().is_empty());
        let r = ExclusionRules::from_json(r#"{"failed_checks_at_least":2,"screen_below_minimum":true}"#).unwrap();
        assert_eq!(r.failed_checks_at_least, Some(2));
        assert_eq!(ExclusionRules::from_json(&r.to_json()).unwrap(), r);
        for bad in [
            r#"{"failed_checks_at_least":0}"#,
            r#"{"median_time_below_ms":-1}"#,
            r#"{"hidden_above_ms":1e300}"#,
            r#"{"typo":1}"#,
            "[",
        ] {
            assert!(ExclusionRules::from_json(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn the_accumulator_counts_checks_apart_and_takes_valid_times_only() {
        let mut acc = QualityAccumulator::new();
        let t = |time_ms, attention_check, failed, hidden: f64, timing_invalid| TrialQuality {
            practice: false,
            attention_check,
            failed,
            time_ms,
            hidden_ms: Some(hidden),
            focus_losses: Some(u32::from(hidden > 0.0)),
            timing_invalid,
            fullscreen_exits: Some(0),
        };
        acc.trial("a", &t(1000.0, false, None, 0.0, false));
        acc.trial("a", &t(3000.0, false, None, 0.0, false));
        acc.trial("a", &t(90_000.0, false, None, 60_000.0, true));
        acc.trial("a", &t(500.0, true, Some(true), 0.0, false));
        acc.trial("a", &t(500.0, true, Some(false), 0.0, false));
        acc.trial(
            "a",
            &TrialQuality {
                practice: true,
                time_ms: 1.0,
                ..TrialQuality::default()
            },
        );
        // Hidden during a practice trial and a check: their hidden time is the
        // participant's, but no counted time is invalid for it.
        acc.trial(
            "a",
            &TrialQuality {
                practice: true,
                hidden_ms: Some(500.0),
                focus_losses: Some(1),
                timing_invalid: true,
                ..TrialQuality::default()
            },
        );
        acc.trial("a", &t(700.0, true, Some(false), 400.0, true));
        acc.screen("a", 1280, 800);
        acc.screen("a", 800, 600);
        acc.screen("a", 1920, 1080);
        acc.participant("b");
        let s = acc.finish();
        assert_eq!(s.len(), 2);
        let a = &s[0];
        assert_eq!((a.checks, a.failed_checks, a.trials), (3, 1, 3));
        assert_eq!(a.median_time_ms, Some(2000.0), "the invalid time is left out");
        assert_eq!((a.hidden_ms, a.focus_losses, a.timing_invalid), (60_900.0, 3, 1));
        assert_eq!(a.smallest_screen, Some([800, 600]));
        assert_eq!(s[1].median_time_ms, None);
    }

    #[test]
    fn signals_are_checked_at_their_edges() {
        let device = DeviceRecord {
            screen_width: 390,
            screen_height: 844,
            viewport_width: 390,
            viewport_height: 664,
            device_pixel_ratio: 3.0,
            user_agent: "x".repeat(MAX_USER_AGENT_CHARS + 10),
            pointer: "touch".into(),
            stimulus_css_px: Some(358.0),
            stimulus_device_px: Some(1074.0),
        };
        assert_eq!(device.clone().checked().unwrap().user_agent.len(), MAX_USER_AGENT_CHARS);
        for bad in [
            DeviceRecord {
                screen_width: 0,
                ..device.clone()
            },
            DeviceRecord {
                device_pixel_ratio: 0.0,
                ..device.clone()
            },
            DeviceRecord {
                device_pixel_ratio: f64::NAN,
                ..device.clone()
            },
            DeviceRecord {
                pointer: "stylus".into(),
                ..device.clone()
            },
            DeviceRecord {
                stimulus_css_px: Some(-1.0),
                ..device.clone()
            },
        ] {
            assert!(bad.checked().is_err());
        }
        let ok = TrialSignals {
            hidden_ms: Some(TIMING_INVALID_HIDDEN_MS),
            focus_losses: Some(1),
            ..TrialSignals::default()
        };
        assert!(ok.check().is_ok());
        assert_eq!(ok.timing_invalid(), Some(true));
        let short = TrialSignals {
            hidden_ms: Some(TIMING_INVALID_HIDDEN_MS - 1.0),
            ..ok.clone()
        };
        assert_eq!(short.timing_invalid(), Some(false));
        assert_eq!(short.timing_invalid_reason(), None);
        assert_eq!(ok.timing_invalid_reason().as_deref(), Some("hidden"));
        assert_eq!(TrialSignals::default().timing_invalid(), None);
        // An outage or a resize alone spoils the time; every reason is named, in order.
        let outage = TrialSignals {
            outage_ms: Some(0.5),
            ..TrialSignals::default()
        };
        assert_eq!(outage.timing_invalid(), Some(true));
        assert_eq!(outage.timing_invalid_reason().as_deref(), Some("outage"));
        let calm = TrialSignals {
            outage_ms: Some(0.0),
            resizes: Some(0),
            ..TrialSignals::default()
        };
        assert_eq!(calm.timing_invalid(), Some(false));
        let all = TrialSignals {
            resizes: Some(2),
            outage_ms: Some(6000.0),
            ..ok.clone()
        };
        assert_eq!(all.timing_invalid_reason().as_deref(), Some("hidden,outage,resize"));
        for bad in [
            TrialSignals {
                outage_ms: Some(-1.0),
                ..TrialSignals::default()
            },
            TrialSignals {
                outage_ms: Some(f64::NAN),
                ..TrialSignals::default()
            },
            TrialSignals {
                resizes: Some(MAX_EVENTS_PER_TRIAL + 1),
                ..TrialSignals::default()
            },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
        for bad in [
            TrialSignals {
                hidden_ms: Some(-1.0),
                ..ok.clone()
            },
            TrialSignals {
                hidden_ms: Some(f64::INFINITY),
                ..ok.clone()
            },
            TrialSignals {
                focus_losses: Some(0),
                ..ok.clone()
            },
            TrialSignals {
                fullscreen_exits: Some(MAX_EVENTS_PER_TRIAL + 1),
                ..ok.clone()
            },
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn attention_checks_fail_past_their_edges() {
        let shape = |a| TrialScores {
            angle_error_deg: Some(a),
            ..TrialScores::default()
        };
        assert_eq!(
            attention_failed(Part::Shape, &shape(ATTENTION_MAX_ANGLE_DEG)),
            Some(false)
        );
        assert_eq!(
            attention_failed(Part::Shape, &shape(ATTENTION_MAX_ANGLE_DEG + 1e-9)),
            Some(true)
        );
        let depth = |e| TrialScores {
            depth_error: Some(e),
            ..TrialScores::default()
        };
        assert_eq!(attention_failed(Part::Depth, &depth(0)), Some(false));
        assert_eq!(attention_failed(Part::Depth, &depth(1)), Some(true));
        assert_eq!(attention_failed(Part::Text, &depth(1)), None);
        assert_eq!(attention_failed_values(Part::Depth, None, Some(1.0)), Some(true));
    }

    #[test]
    fn the_csv_signals_name_the_participants_the_rules_name() {
        let trials = "participant,part,practice,attention_check,attention_failed,time_ms,angle_error_deg,depth_error,hidden_ms,focus_losses,timing_invalid,fullscreen_exits\r\n\
            1,shape,0,0,,1200,10,,0,0,0,0\r\n\
            1,shape,0,1,1,400,45,,0,0,0,0\r\n\
            2,depth,0,1,,900,,0,0,0,0,0\r\n\
            2,depth,0,0,,300,,1,20000,2,1,0\r\n\
            2,depth,0,0,,350,,0,0,0,0,0\r\n\
            3,text,1,0,,5,,,0,0,0,0\r\n";
        let people = "participant,screen_width,screen_height,smallest_screen_width,smallest_screen_height\r\n1,1280,800,1280,800\r\n2,1280,800,800,600\r\n3,,,,\r\n";
        let s = signals_from_csv(trials.as_bytes(), Some(people.as_bytes())).unwrap();
        assert_eq!(s.len(), 3);
        assert_eq!((s[0].checks, s[0].failed_checks), (1, 1));
        // Participant 2's depth check is scored from depth_error (no attention_failed).
        assert_eq!((s[1].checks, s[1].failed_checks), (1, 0));
        assert_eq!(s[1].median_time_ms, Some(350.0), "the invalid time is left out");
        assert_eq!(s[1].smallest_screen, Some([800, 600]));
        let rules = ExclusionRules {
            failed_checks_at_least: Some(1),
            hidden_above_ms: Some(10_000.0),
            screen_below_minimum: true,
            ..ExclusionRules::default()
        };
        let p = preview(&rules, &s, [1024, 700]);
        let named: Vec<(&str, Vec<Rule>)> = p
            .excluded
            .iter()
            .map(|(w, h)| (w.as_str(), h.iter().map(|x| x.rule).collect()))
            .collect();
        assert_eq!(
            named,
            [
                ("1", vec![Rule::FailedChecks]),
                ("2", vec![Rule::Hidden, Rule::SmallScreen])
            ]
        );
        let broken = "participant,part,time_ms,attention_check\r\n1,shape,12,2\r\n";
        assert!(
            signals_from_csv(broken.as_bytes(), None)
                .unwrap_err()
                .0
                .contains("line 2")
        );
        assert!(signals_from_csv(b"part,time_ms\r\n", None).is_err());
    }

    #[test]
    fn kept_participants_are_read_strictly_and_an_old_file_keeps_nobody() {
        let people =
            "participant,state,kept_despite_rules\r\n1,finished,0\r\n2,finished,1\r\n3,started,\r\n4,excluded,1\r\n";
        assert_eq!(
            kept_from_csv(people.as_bytes()).unwrap(),
            BTreeSet::from(["2".to_string()])
        );
        assert!(
            kept_from_csv(b"participant,state\r\n1,finished\r\n")
                .unwrap()
                .is_empty()
        );
        let e = kept_from_csv(b"participant,kept_despite_rules\r\n1,yes\r\n")
            .unwrap_err()
            .0;
        assert!(e.contains("line 2") && e.contains("kept_despite_rules"), "{e}");
    }

    #[test]
    fn fitting_takes_either_orientation() {
        assert!(fits(320, 480, [320, 480]));
        assert!(fits(480, 320, [320, 480]));
        assert!(!fits(319, 480, [320, 480]));
        assert!(!fits(320, 479, [480, 320]));
    }
}
