//! What the consent screen states that the researcher does not write: the list of what
//! this study records, generated from its settings (so it is true, and never "nothing
//! else" unless that is so), and the expected duration, estimated from the plan.
//!
//! **The estimate.** Σ over parts of (trials in the part × the part's median time per
//! trial) + [`OVERHEAD_S`] for the screens between trials. A part's median is the study's
//! own once it has [`OWN_MEDIAN_AFTER`] timed trials of that part (pilot runs included:
//! they are what a study has before it opens), else the documented default
//! ([`DEFAULT_MEDIAN_S`]). Times that do not count (`timing_invalid`) are left out. The
//! estimate is rounded up to whole minutes, at least 1.

use diaphane_study::Part;
use diaphane_study::plan::plan;

use crate::store::{Store, StoreError, Study};

/// Default median seconds per trial before a study has its own: shape 9.5 s and depth
/// 7.5 s, the thesis's completion times (sec. 5.3, fig. 5.7 and 5.9: the methods' means
/// run 6.6–11.9 s for a gauge and 4.5–9.6 s for a depth decision); text 6 s, which the
/// thesis does not report (reading a 4–8 letter word and typing it).
pub const DEFAULT_MEDIAN_S: [(Part, f64); 3] = [(Part::Shape, 9.5), (Part::Depth, 7.5), (Part::Text, 6.0)];

/// Seconds for what is not a trial: the consent, the registration, each part's
/// instructions and the practice feedback (about two minutes in all, read at ease).
pub const OVERHEAD_S: f64 = 120.0;

/// Timed trials of a part after which its median comes from the study itself.
pub const OWN_MEDIAN_AFTER: usize = 10;

/// Most recent trials per part the study's own median is taken over.
const MEDIAN_OVER: i64 = 5_000;

/// Where a part's median came from.
#[derive(Clone, Debug, PartialEq)]
pub enum Source {
    Default,
    /// The study's own timed trials, how many.
    Study {
        trials: usize,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct PartEstimate {
    pub part: Part,
    /// Trials a participant answers in this part (practice and attention checks too).
    pub trials: usize,
    pub median_s: f64,
    pub source: Source,
}

impl PartEstimate {
    /// How the settings page says it.
    pub fn explained(&self) -> String {
        format!(
            "{}: {} trials × {:.1} s ({})",
            self.part.as_str(),
            self.trials,
            self.median_s,
            match self.source {
                Source::Default => "the default median".to_string(),
                Source::Study { trials } => format!("this study's median over {trials} timed trials"),
            }
        )
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    pub minutes: u32,
    pub parts: Vec<PartEstimate>,
}

impl Estimate {
    /// The sentence the consent screen shows, in `language`.
    pub fn sentence(&self, language: diaphane_i18n::Language) -> String {
        diaphane_i18n::message(
            language,
            "consent-duration",
            &[("minutes", diaphane_i18n::Arg::Number(f64::from(self.minutes)))],
        )
    }
}

/// The estimate from the plan's trial counts and each part's median (`own`: the study's
/// timed trials per part, when it has them).
pub fn estimate_from(trials: &[(Part, usize)], own: &[(Part, Vec<f64>)]) -> Estimate {
    let mut total = OVERHEAD_S;
    let mut parts = Vec::new();
    for &(part, default) in &DEFAULT_MEDIAN_S {
        let n = trials.iter().filter(|(p, _)| *p == part).map(|(_, n)| n).sum::<usize>();
        if n == 0 {
            continue;
        }
        let times: Vec<f64> = own
            .iter()
            .filter(|(p, _)| *p == part)
            .flat_map(|(_, t)| t.iter().copied())
            .filter(|t| t.is_finite() && *t > 0.0)
            .collect();
        let (median_s, source) = match median(&times) {
            Some(m) if times.len() >= OWN_MEDIAN_AFTER => (m / 1000.0, Source::Study { trials: times.len() }),
            _ => (default, Source::Default),
        };
        total += n as f64 * median_s;
        parts.push(PartEstimate {
            part,
            trials: n,
            median_s,
            source,
        });
    }
    Estimate {
        minutes: ((total / 60.0).ceil() as u32).max(1),
        parts,
    }
}

fn median(v: &[f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let k = s.len() / 2;
    Some(if s.len() % 2 == 1 {
        s[k]
    } else {
        (s[k - 1] + s[k]) / 2.0
    })
}

/// The study's estimate: the first cell's plan (every cell has the same trials), with the
/// study's own medians where it has enough trials.
pub async fn estimate(store: &Store, study: &Study) -> Result<Estimate, StoreError> {
    let planned = plan(&study.package, 0, 0).map_err(|e| StoreError::Corrupt(e.to_string()))?;
    let trials: Vec<(Part, usize)> = [Part::Shape, Part::Depth, Part::Text]
        .into_iter()
        .map(|p| (p, planned.iter().filter(|t| t.part == p).count()))
        .collect();
    let mut own = Vec::new();
    for (part, _) in &trials {
        own.push((
            *part,
            store.recent_times_ms(study.id, part.as_str(), MEDIAN_OVER).await?,
        ));
    }
    Ok(estimate_from(&trials, &own))
}

/// What this study records about a participant, as the consent screen lists it, in
/// the study's language: from its settings, so that switching one on or off changes the
/// list. Then the participant's rights (GDPR art. 13): how to withdraw, and how long
/// what identifies them is kept.
pub fn recorded(study: &Study) -> Vec<String> {
    let lang = study.language();
    let m = |id: &str| diaphane_i18n::message(lang, id, &[]);
    let mut out = vec![m("recorded-answers"), m("recorded-age-gender")];
    out.push(m(if study.prolific_study_id.is_some() {
        "recorded-ids-prolific"
    } else {
        "recorded-ids-link"
    }));
    out.push(m("recorded-device"));
    out.push(m(if study.fullscreen {
        "recorded-signals-fullscreen"
    } else {
        "recorded-signals"
    }));
    for id in [
        "recorded-times",
        "recorded-browser",
        "recorded-reports",
        "recorded-address",
        "rights-withdraw",
    ] {
        out.push(m(id));
    }
    out.push(match study.retention_days {
        None => m("rights-retention-none"),
        Some(days) => diaphane_i18n::message(
            lang,
            "rights-retention-days",
            &[("days", diaphane_i18n::Arg::Number(days as f64))],
        ),
    });
    out
}

/// Everything the consent screen shows, and its version: the hash a participant's
/// consent is recorded with. Editing the text, the contact or a setting that changes
/// the list makes a new version; a page that shows an older one is refused at consent.
#[derive(Clone, Debug, PartialEq)]
pub struct ConsentVersion {
    pub version: String,
    pub language: diaphane_i18n::Language,
    pub consent: String,
    pub recorded: Vec<String>,
    pub contact: String,
}

impl ConsentVersion {
    pub fn of(study: &Study) -> ConsentVersion {
        let (language, consent, recorded, contact) = (
            study.language(),
            study.consent_text.clone(),
            recorded(study),
            study.contact_text.clone(),
        );
        // Length-prefixed fields: no two different screens hash alike.
        let mut h = blake3::Hasher::new_derive_key("diaphane consent version v1");
        let mut field = |t: &str| {
            h.update(&(t.len() as u64).to_le_bytes());
            h.update(t.as_bytes());
        };
        field(language.code());
        field(&consent);
        field(&contact);
        for line in &recorded {
            field(line);
        }
        let version = h.finalize().to_hex()[..16].to_string();
        ConsentVersion {
            version,
            language,
            consent,
            recorded,
            contact,
        }
    }
}
