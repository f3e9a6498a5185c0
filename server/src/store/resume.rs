//! Resume codes: how a participant continues on another browser or device without a
//! panel id being a password. A code is shown once, at consent; the store keeps only
//! its keyed hash, so a copy of the database does not hand out participations.

use sqlx::Row;

use super::participants::ParticipantState;
use super::{Participant, Store, StoreError};

/// Characters in a resume code (from [`super::random_code`]'s 31 letters and digits
/// without look-alikes: about 49.5 bits), shown as two groups of five.
pub const RESUME_CODE_LEN: usize = 10;

/// A code as the participant typed it, in the form it is hashed: upper case, without
/// the spaces and dashes a person puts in; `None` when it cannot be a code (wrong
/// length or a character codes never have).
pub fn normalise_resume_code(typed: &str) -> Option<String> {
    normalise_code(typed, RESUME_CODE_LEN)
}

/// A code of [`super::random_code`]'s alphabet as typed, in the form it is hashed: upper
/// case, without spaces and dashes; `None` unless it has `len` characters of that
/// alphabet. Resume and withdrawal codes share it.
pub(super) fn normalise_code(typed: &str, len: usize) -> Option<String> {
    let code: String = typed
        .chars()
        .filter(|c| !c.is_whitespace() && *c != '-')
        .map(|c| c.to_ascii_uppercase())
        .collect();
    (code.chars().count() == len && code.bytes().all(|c| super::CODE_ALPHABET.contains(&c))).then_some(code)
}

/// A code as it is shown: `ABCDE-FGHJK`.
pub fn display_resume_code(code: &str) -> String {
    let (a, b) = code.split_at(code.len() / 2);
    format!("{a}-{b}")
}

/// The stored form of a study's code: BLAKE3 in key-derivation mode, so that a code's
/// hash in one study says nothing about another's.
fn resume_hash(study_id: i64, code: &str) -> String {
    let mut h = blake3::Hasher::new_derive_key("diaphane resume code v1");
    h.update(&study_id.to_le_bytes());
    h.update(code.as_bytes());
    h.finalize().to_hex().to_string()
}

impl Store {
    /// Issues a new resume code for a participant (replacing any earlier one, which no
    /// longer resumes) and returns it as shown. Only its hash is stored.
    pub async fn issue_resume_code(&self, participant: &Participant) -> Result<String, StoreError> {
        // Two participants of one study drawing the same code is about n²/2⁵⁰: never in
        // practice, and a fresh draw if it happens (the index is unique).
        for _ in 0..4 {
            let code = super::random_code(RESUME_CODE_LEN);
            let r = sqlx::query("UPDATE participants SET resume_hash = $1 WHERE id = $2")
                .bind(resume_hash(participant.study_id, &code))
                .bind(participant.id)
                .execute(&self.writes)
                .await;
            match r {
                Ok(_) => return Ok(display_resume_code(&code)),
                Err(sqlx::Error::Database(d)) if d.is_unique_violation() => continue,
                Err(e) => return Err(e.into()),
            }
        }
        Err(StoreError::Corrupt("four resume codes in a row were taken".into()))
    }

    /// The started participant of an open study whose resume code this is, seen now.
    /// A code that is not one, or is nobody's, is [`StoreError::NotFound`] (the two are
    /// answered alike); a finished or excluded participation is
    /// [`StoreError::Finished`].
    pub async fn resume_with_code(&self, slug: &str, typed: &str, now: i64) -> Result<Participant, StoreError> {
        let study = self.study(slug).await?;
        if study.status != super::StudyStatus::Open {
            return Err(StoreError::NotOpen(format!(
                "this study is not taking participants at the moment (it is {})",
                study.status
            )));
        }
        let unknown = || StoreError::NotFound("no participation has this resume code: please check it".into());
        let code = normalise_resume_code(typed).ok_or_else(unknown)?;
        let token: Option<String> =
            sqlx::query_scalar("SELECT token FROM participants WHERE study_id = $1 AND resume_hash = $2")
                .bind(study.id)
                .bind(resume_hash(study.id, &code))
                .fetch_optional(&self.pool)
                .await?;
        let token = token.ok_or_else(unknown)?;
        let p = self.participant(&token, now).await?;
        match p.state {
            ParticipantState::Started => Ok(p),
            ParticipantState::Finished => Err(StoreError::Finished("you have already taken part in this study".into())),
            ParticipantState::Excluded => Err(StoreError::Finished("this participation has ended".into())),
        }
    }

    /// Whether a participant has a resume code (tests and the monitor; never the code).
    pub async fn has_resume_code(&self, participant_id: i64) -> Result<bool, StoreError> {
        let row = sqlx::query("SELECT resume_hash FROM participants WHERE id = $1")
            .bind(participant_id)
            .fetch_one(&self.pool)
            .await?;
        Ok(row.try_get::<Option<String>, _>("resume_hash")?.is_some())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_typed_code_is_read_as_people_type_it() {
        assert_eq!(normalise_resume_code("abcde-fghjk").as_deref(), Some("ABCDEFGHJK"));
        assert_eq!(normalise_resume_code(" ABCDE FGHJK ").as_deref(), Some("ABCDEFGHJK"));
        // Look-alikes codes never contain, a wrong length, nothing at all.
        assert_eq!(normalise_resume_code("ABCDE-FGHJ0"), None);
        assert_eq!(normalise_resume_code("ABCDE-FGHJI"), None);
        assert_eq!(normalise_resume_code("ABCDE-FGHJ"), None);
        assert_eq!(normalise_resume_code("ABCDE-FGHJKL"), None);
        assert_eq!(normalise_resume_code(""), None);
        assert_eq!(normalise_resume_code("ÄBCDE-FGHJK"), None);
    }

    #[test]
    fn a_drawn_code_reads_back_and_hashes_per_study() {
        for _ in 0..100 {
            let code = super::super::random_code(RESUME_CODE_LEN);
            let shown = display_resume_code(&code);
            assert_eq!(shown.len(), RESUME_CODE_LEN + 1);
            assert_eq!(normalise_resume_code(&shown).as_deref(), Some(code.as_str()));
            assert_ne!(resume_hash(1, &code), resume_hash(2, &code));
            assert!(!resume_hash(1, &code).contains(&code));
        }
    }
}
