//! What a participant's page could not get past, and the way out it offers: a problem
//! report (a stimulus that kept failing, an error in the page), kept beside the study so
//! that the monitor shows it, and the participant's withdrawal from that screen.

use sqlx::Row;

use super::{Store, StoreError, now_rfc3339};

/// The kinds of problem a page reports.
pub const PROBLEM_KINDS: [&str; 3] = ["stimulus", "error", "network"];
/// Most characters of a problem's detail kept (the rest is cut, and the cut said).
pub const MAX_PROBLEM_DETAIL: usize = 500;
/// A reference is what the participant quotes: 6–32 letters, digits and '-'.
pub const MAX_PROBLEM_REFERENCE: usize = 32;
/// Most reports kept per study: a page that reports in a loop cannot fill the disk.
pub const MAX_PROBLEMS_PER_STUDY: i64 = 10_000;

/// A problem as the page reported it.
#[derive(Clone, Debug, PartialEq)]
pub struct NewProblem {
    pub reference: String,
    pub kind: String,
    pub detail: String,
    pub trial_key: String,
}

/// A stored problem, as the monitor lists it.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub participant_id: Option<i64>,
    pub reference: String,
    pub kind: String,
    pub detail: String,
    pub trial_key: String,
    pub created_at: String,
}

/// The most characters of anything that may carry a client's input (an error's
/// message, a record left out) one log line takes: with [`cut`], no log line carries
/// more than about 1 KB of it, however large the request (before, one join with a 60 KB
/// `pointer` wrote a 60,224-character line).
pub const MAX_LOGGED_CHARS: usize = 1000;

/// `s` cut to at most `max` characters, saying how many were cut.
pub fn cut(s: &str, max: usize) -> String {
    let n = s.chars().count();
    if n <= max {
        return s.to_string();
    }
    let mut out: String = s.chars().take(max).collect();
    out.push_str(&format!("… ({} more characters)", n - max));
    out
}

impl NewProblem {
    /// What a report must be: a known kind, a reference of the page's alphabet, no NUL;
    /// the detail and the trial key are cut to their bounds.
    pub fn checked(mut self) -> Result<NewProblem, StoreError> {
        if !PROBLEM_KINDS.contains(&self.kind.as_str()) {
            return Err(StoreError::Invalid(format!(
                "a problem's kind is one of {}, got {:?}",
                PROBLEM_KINDS.join(", "),
                cut(&self.kind, 40)
            )));
        }
        let r = &self.reference;
        if !(6..=MAX_PROBLEM_REFERENCE).contains(&r.len()) || !r.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-')
        {
            return Err(StoreError::Invalid(format!(
                "a problem's reference is 6–{MAX_PROBLEM_REFERENCE} letters, digits or '-'"
            )));
        }
        self.detail = cut(&self.detail.replace('\0', ""), MAX_PROBLEM_DETAIL);
        self.trial_key = cut(&self.trial_key.replace('\0', ""), 200);
        Ok(self)
    }
}

impl Store {
    /// Keeps a page's problem report (at most [`MAX_PROBLEMS_PER_STUDY`] per study; beyond
    /// it nothing more is kept, and `false` says so).
    pub async fn record_problem(
        &self,
        study_id: i64,
        participant_id: Option<i64>,
        p: &NewProblem,
    ) -> Result<bool, StoreError> {
        let stored = sqlx::query(
            "INSERT INTO page_problems (study_id, participant_id, reference, kind, detail, trial_key, created_at) \
             SELECT $1, $2, $3, $4, $5, $6, $7 WHERE (SELECT COUNT(*) FROM page_problems WHERE study_id = $8) < $9",
        )
        .bind(study_id)
        .bind(participant_id)
        .bind(&p.reference)
        .bind(&p.kind)
        .bind(&p.detail)
        .bind(&p.trial_key)
        .bind(now_rfc3339())
        .bind(study_id)
        .bind(MAX_PROBLEMS_PER_STUDY)
        .execute(&self.writes)
        .await?
        .rows_affected();
        Ok(stored == 1)
    }

    /// The study's most recent problem reports, newest first.
    pub async fn recent_problems(&self, study_id: i64, limit: i64) -> Result<Vec<Problem>, StoreError> {
        let rows = sqlx::query(
            "SELECT participant_id, reference, kind, detail, trial_key, created_at FROM page_problems \
             WHERE study_id = $1 ORDER BY id DESC LIMIT $2",
        )
        .bind(study_id)
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(Problem {
                    participant_id: r.try_get("participant_id")?,
                    reference: r.try_get("reference")?,
                    kind: r.try_get("kind")?,
                    detail: r.try_get("detail")?,
                    trial_key: r.try_get("trial_key")?,
                    created_at: r.try_get("created_at")?,
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cut_keeps_short_text_and_says_what_it_cut() {
        assert_eq!(cut("abc", 3), "abc");
        assert_eq!(cut("", 0), "");
        assert_eq!(cut("abcdé", 3), "abc… (2 more characters)");
    }

    #[test]
    fn reports_are_checked_and_bounded() {
        let ok = NewProblem {
            reference: "K7Q2-M9XA".into(),
            kind: "stimulus".into(),
            detail: "x".repeat(10_000),
            trial_key: "depth:a:0".into(),
        };
        let c = ok.clone().checked().unwrap();
        assert!(c.detail.chars().count() < MAX_PROBLEM_DETAIL + 40, "{}", c.detail.len());
        for bad in [
            NewProblem {
                kind: "crash".into(),
                ..ok.clone()
            },
            NewProblem {
                reference: "abc".into(),
                ..ok.clone()
            },
            NewProblem {
                reference: "<script>alert(1)</script>".into(),
                ..ok.clone()
            },
        ] {
            assert!(bad.checked().is_err());
        }
    }
}
