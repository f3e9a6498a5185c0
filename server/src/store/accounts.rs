//! Experimenters (dashboard accounts), their login sessions, and their roles on studies.
//! Passwords arrive here already hashed (`crate::auth`); session tokens arrive hashed
//! too, so the database never holds a credential that logs anyone in.

use sqlx::Row;
use sqlx::any::AnyRow;

use super::{Store, StoreError, StudySummary, conflict_if_taken, now_rfc3339, study_summary};

/// A study role, ordered: an owner may do everything a member may.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Role {
    /// Watches progress, reads results, downloads CSV.
    Member,
    /// Also changes the study (settings, status, participants' exclusion, members).
    Owner,
}

impl Role {
    pub fn as_str(self) -> &'static str {
        match self {
            Role::Member => "member",
            Role::Owner => "owner",
        }
    }

    pub fn parse(s: &str) -> Option<Role> {
        match s {
            "member" => Some(Role::Member),
            "owner" => Some(Role::Owner),
            _ => None,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Experimenter {
    pub id: i64,
    pub email: String,
    /// Sees and manages every study, and creates accounts.
    pub is_admin: bool,
}

/// A live login session.
#[derive(Clone, Debug)]
pub struct Session {
    pub experimenter: Experimenter,
    pub csrf_token: String,
    /// Unix seconds.
    pub expires_at: i64,
}

/// The one spelling of an address that is stored and looked up: trimmed, lower case.
/// Refuses what cannot be an address (no `@`, spaces, longer than RFC 5321's 254).
pub fn normalise_email(email: &str) -> Result<String, StoreError> {
    let e = email.trim().to_lowercase();
    let ok = e.len() <= 254
        && !e.chars().any(|c| c.is_whitespace() || c.is_control())
        && matches!(e.split_once('@'), Some((local, domain)) if !local.is_empty() && !domain.is_empty() && !domain.contains('@'));
    if ok {
        Ok(e)
    } else {
        Err(StoreError::Invalid(format!(
            "{:?} is not an e-mail address",
            email.trim()
        )))
    }
}

fn experimenter(r: &AnyRow) -> Result<Experimenter, StoreError> {
    Ok(Experimenter {
        id: r.try_get("id")?,
        email: r.try_get("email")?,
        is_admin: r.try_get::<i64, _>("is_admin")? != 0,
    })
}

impl Store {
    /// Creates an account; an address that has one already is a conflict.
    pub async fn create_experimenter(
        &self,
        email: &str,
        password_hash: &str,
        is_admin: bool,
    ) -> Result<Experimenter, StoreError> {
        let email = normalise_email(email)?;
        let id: std::result::Result<i64, _> = sqlx::query_scalar(
            "INSERT INTO experimenters (email, password_hash, is_admin, created_at) VALUES ($1, $2, $3, $4) RETURNING id",
        )
        .bind(&email)
        .bind(password_hash)
        .bind(i64::from(is_admin))
        .bind(now_rfc3339())
        .fetch_one(&self.writes)
        .await;
        let id = conflict_if_taken(id, || format!("an account for {email} exists already"))?;
        Ok(Experimenter { id, email, is_admin })
    }

    /// The account and its password hash, for logging in (`None`: no such account).
    pub async fn experimenter_credentials(&self, email: &str) -> Result<Option<(Experimenter, String)>, StoreError> {
        let Ok(email) = normalise_email(email) else {
            return Ok(None);
        };
        let row = sqlx::query("SELECT id, email, is_admin, password_hash FROM experimenters WHERE email = $1")
            .bind(email)
            .fetch_optional(&self.pool)
            .await?;
        row.map(|r| Ok((experimenter(&r)?, r.try_get("password_hash")?)))
            .transpose()
    }

    /// The first administrator's id (what `diaphane models add` owns a model by when no
    /// account is named), if there is one.
    pub async fn first_admin(&self) -> Result<Option<i64>, StoreError> {
        Ok(
            sqlx::query_scalar("SELECT id FROM experimenters WHERE is_admin = 1 ORDER BY id LIMIT 1")
                .fetch_optional(&self.pool)
                .await?,
        )
    }

    pub async fn experimenter_by_email(&self, email: &str) -> Result<Option<Experimenter>, StoreError> {
        Ok(self.experimenter_credentials(email).await?.map(|(e, _)| e))
    }

    pub async fn experimenters(&self) -> Result<Vec<Experimenter>, StoreError> {
        let rows = sqlx::query("SELECT id, email, is_admin FROM experimenters ORDER BY email")
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(experimenter).collect()
    }

    /// Changes an account's password and ends all its sessions.
    pub async fn set_password(&self, experimenter_id: i64, password_hash: &str) -> Result<(), StoreError> {
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        sqlx::query("UPDATE experimenters SET password_hash = $1 WHERE id = $2")
            .bind(password_hash)
            .bind(experimenter_id)
            .execute(&mut *tx)
            .await?;
        sqlx::query("DELETE FROM sessions WHERE experimenter_id = $1")
            .bind(experimenter_id)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    pub async fn create_session(
        &self,
        experimenter_id: i64,
        token_hash: &str,
        csrf_token: &str,
        expires_at: i64,
    ) -> Result<(), StoreError> {
        sqlx::query(
            "INSERT INTO sessions (token_hash, experimenter_id, csrf_token, created_at, expires_at) VALUES ($1, $2, $3, $4, $5)",
        )
        .bind(token_hash)
        .bind(experimenter_id)
        .bind(csrf_token)
        .bind(now_rfc3339())
        .bind(expires_at)
        .execute(&self.writes)
        .await?;
        Ok(())
    }

    /// The session of a token hash, if it exists and has not expired at `now`.
    pub async fn session(&self, token_hash: &str, now: i64) -> Result<Option<Session>, StoreError> {
        let row = sqlx::query(
            "SELECT e.id, e.email, e.is_admin, s.csrf_token, s.expires_at FROM sessions s \
             JOIN experimenters e ON e.id = s.experimenter_id WHERE s.token_hash = $1 AND s.expires_at > $2",
        )
        .bind(token_hash)
        .bind(now)
        .fetch_optional(&self.pool)
        .await?;
        row.map(|r| {
            Ok(Session {
                experimenter: experimenter(&r)?,
                csrf_token: r.try_get("csrf_token")?,
                expires_at: r.try_get("expires_at")?,
            })
        })
        .transpose()
    }

    /// Ends a session, and (housekeeping) every expired one.
    pub async fn delete_session(&self, token_hash: &str, now: i64) -> Result<(), StoreError> {
        sqlx::query("DELETE FROM sessions WHERE token_hash = $1 OR expires_at <= $2")
            .bind(token_hash)
            .bind(now)
            .execute(&self.writes)
            .await?;
        Ok(())
    }

    /// The experimenter's role on the study (administrators have none unless given one;
    /// the HTTP side treats them as owners everywhere).
    pub async fn role(&self, study_id: i64, experimenter_id: i64) -> Result<Option<Role>, StoreError> {
        let role: Option<String> =
            sqlx::query_scalar("SELECT role FROM study_members WHERE study_id = $1 AND experimenter_id = $2")
                .bind(study_id)
                .bind(experimenter_id)
                .fetch_optional(&self.pool)
                .await?;
        role.map(|r| Role::parse(&r).ok_or_else(|| StoreError::Corrupt(format!("role {r:?}"))))
            .transpose()
    }

    /// Gives a role on the study, changes it, or (`None`) takes it away. The last owner
    /// cannot be demoted or removed: a study always has someone who can manage it.
    pub async fn set_role(&self, study_id: i64, experimenter_id: i64, role: Option<Role>) -> Result<(), StoreError> {
        // The study's lock first (SQLite: the write lock; Postgres: its row), so that two
        // owners demoting each other at once cannot both see another owner left.
        let mut tx = super::begin_write(&self.writes, self.backend).await?;
        if self.backend == super::Backend::Postgres {
            sqlx::query("SELECT id FROM studies WHERE id = $1 FOR UPDATE")
                .bind(study_id)
                .fetch_optional(&mut *tx)
                .await?;
        }
        let current: Option<String> =
            sqlx::query_scalar("SELECT role FROM study_members WHERE study_id = $1 AND experimenter_id = $2")
                .bind(study_id)
                .bind(experimenter_id)
                .fetch_optional(&mut *tx)
                .await?;
        if current.as_deref() == Some("owner") && role != Some(Role::Owner) {
            let owners: i64 =
                sqlx::query_scalar("SELECT COUNT(*) FROM study_members WHERE study_id = $1 AND role = 'owner'")
                    .bind(study_id)
                    .fetch_one(&mut *tx)
                    .await?;
            if owners <= 1 {
                return Err(StoreError::Conflict(
                    "the last owner of a study cannot be demoted or removed; make someone else owner first".into(),
                ));
            }
        }
        match role {
            None => {
                sqlx::query("DELETE FROM study_members WHERE study_id = $1 AND experimenter_id = $2")
                    .bind(study_id)
                    .bind(experimenter_id)
                    .execute(&mut *tx)
                    .await?;
            }
            Some(role) => {
                sqlx::query(
                    "INSERT INTO study_members (study_id, experimenter_id, role) VALUES ($1, $2, $3) \
                     ON CONFLICT (study_id, experimenter_id) DO UPDATE SET role = excluded.role",
                )
                .bind(study_id)
                .bind(experimenter_id)
                .bind(role.as_str())
                .execute(&mut *tx)
                .await?;
            }
        }
        tx.commit().await?;
        Ok(())
    }

    pub async fn members(&self, study_id: i64) -> Result<Vec<(Experimenter, Role)>, StoreError> {
        let rows = sqlx::query(
            "SELECT e.id, e.email, e.is_admin, m.role FROM study_members m JOIN experimenters e ON e.id = m.experimenter_id \
             WHERE m.study_id = $1 ORDER BY m.role DESC, e.email",
        )
        .bind(study_id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                let role: String = r.try_get("role")?;
                Ok((
                    experimenter(r)?,
                    Role::parse(&role).ok_or_else(|| StoreError::Corrupt(format!("role {role:?}")))?,
                ))
            })
            .collect()
    }

    /// The studies an experimenter may see: all of them for an administrator, else
    /// those they have a role on.
    pub async fn visible_studies(&self, who: &Experimenter) -> Result<Vec<StudySummary>, StoreError> {
        if who.is_admin {
            return self.list().await;
        }
        let rows = sqlx::query(
            "SELECT s.slug, s.title, s.status, s.created_at, \
                    (SELECT COUNT(*) FROM scenes c WHERE c.study_id = s.id) AS scenes \
             FROM studies s JOIN study_members m ON m.study_id = s.id WHERE m.experimenter_id = $1 ORDER BY s.id",
        )
        .bind(who.id)
        .fetch_all(&self.pool)
        .await?;
        rows.iter().map(study_summary).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn addresses_are_normalised_and_checked() {
        assert_eq!(normalise_email("  Ada@Example.ORG ").unwrap(), "ada@example.org");
        for bad in ["", "ada", "@example.org", "ada@", "a da@x.org", "a@b@c", "a@x\u{7}.org"] {
            assert!(normalise_email(bad).is_err(), "{bad:?}");
        }
        assert!(normalise_email(&format!("{}@x.org", "a".repeat(260))).is_err());
    }
}
