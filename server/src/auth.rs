//! Experimenters' credentials: Argon2id password hashes (OWASP's parameters, the
//! crate's defaults: m = 19 MiB, t = 2, p = 1), session tokens that are stored only as
//! their blake3 hash, and comparisons that take the same time whatever they compare.

use std::sync::OnceLock;

use argon2::Argon2;
use argon2::password_hash::phc::PasswordHash;
use argon2::password_hash::{PasswordHasher, PasswordVerifier};

/// Shortest and longest password accepted (ASVS 2.1.1 and 2.1.2: at least 12, at
/// least 64 allowed; the upper bound keeps a login from costing unbounded hashing).
pub const MIN_PASSWORD: usize = 12;
pub const MAX_PASSWORD: usize = 256;

/// How long a login lasts, in seconds.
pub const SESSION_SECONDS: i64 = 12 * 3600;

/// A password that cannot be set, and why.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum PasswordError {
    #[error("a password needs at least {MIN_PASSWORD} characters")]
    TooShort,
    #[error("a password may have at most {MAX_PASSWORD} characters")]
    TooLong,
    #[error("hashing the password: {0}")]
    Hashing(String),
}

pub fn check_password_policy(password: &str) -> Result<(), PasswordError> {
    let n = password.chars().count();
    if n < MIN_PASSWORD {
        return Err(PasswordError::TooShort);
    }
    if n > MAX_PASSWORD {
        return Err(PasswordError::TooLong);
    }
    Ok(())
}

/// The PHC string of a new hash with a fresh random salt.
pub fn hash_password(password: &str) -> Result<String, PasswordError> {
    check_password_policy(password)?;
    Argon2::default()
        .hash_password(password.as_bytes())
        .map(|h| h.to_string())
        .map_err(|e| PasswordError::Hashing(e.to_string()))
}

/// Whether `password` matches the stored hash. Without an account (`None`) a dummy
/// hash is verified all the same, so that a login for an unknown address takes as long
/// as one with a wrong password (no user enumeration by timing).
pub fn verify_password(password: &str, stored: Option<&str>) -> bool {
    static DUMMY: OnceLock<String> = OnceLock::new();
    let dummy =
        DUMMY.get_or_init(|| hash_password(&crate::store::random_token()).expect("hashing a random password works"));
    let (hash, real) = match stored {
        Some(h) => (h, true),
        None => (dummy.as_str(), false),
    };
    // Long inputs are refused before hashing, after the same work as a short wrong one.
    let password = if password.chars().count() > MAX_PASSWORD {
        ""
    } else {
        password
    };
    let ok = match PasswordHash::new(hash) {
        Ok(parsed) => Argon2::default().verify_password(password.as_bytes(), &parsed).is_ok(),
        Err(_) => false,
    };
    ok && real
}

/// A new session or CSRF token: 128 random bits, hex.
pub fn new_token() -> String {
    crate::store::random_token()
}

/// What the database keeps of a session token.
pub fn token_hash(token: &str) -> String {
    blake3::hash(token.as_bytes()).to_hex().to_string()
}

/// Equality in time that depends only on the lengths (for CSRF tokens).
pub fn constant_time_eq(a: &str, b: &str) -> bool {
    a.len() == b.len() && a.bytes().zip(b.bytes()).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hashes_verify_only_their_password() {
        let h = hash_password("correct horse battery").unwrap();
        assert!(h.starts_with("$argon2id$v=19$m=19456,t=2,p=1$"), "{h}");
        assert!(verify_password("correct horse battery", Some(&h)));
        assert!(!verify_password("correct horse batterY", Some(&h)));
        assert!(!verify_password("", Some(&h)));
        assert!(!verify_password("correct horse battery", None));
        assert!(!verify_password("correct horse battery", Some("not a hash")));
        assert_ne!(h, hash_password("correct horse battery").unwrap(), "salted");
        assert!(!verify_password(&"x".repeat(10_000), Some(&h)));
    }

    #[test]
    fn policy_and_tokens() {
        assert!(check_password_policy("short").is_err());
        assert!(check_password_policy(&"é".repeat(12)).is_ok());
        assert!(check_password_policy(&"a".repeat(257)).is_err());
        assert!(hash_password("short").is_err());
        let t = new_token();
        assert_eq!(t.len(), 32);
        assert_ne!(t, new_token());
        assert_eq!(token_hash("a").len(), 64);
        assert!(constant_time_eq("abc", "abc") && !constant_time_eq("abc", "abd") && !constant_time_eq("ab", "abc"));
    }
}
