//! Scoring a trial from ground truth (the server scores; the browser only reports what
//! the participant did). Thesis eq. 2.11–2.13 and sec. 5.4.

use std::fmt;

use diaphane_generator::Side;

use crate::part::Part;
use crate::plan::Answer;

/// A user normal is accepted when its length is within this of 1 (the browser sends a
/// unit vector computed in f64; anything further off is a bug or tampering).
pub const UNIT_TOLERANCE: f64 = 1e-6;
/// Below this slant the tilt of a normal is undefined (the needle points at the viewer
/// and every tilt describes the same normal): a tilt error is not reported.
pub const TILT_UNDEFINED_SLANT_DEG: f64 = 0.5;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeScore {
    /// Eq. 2.11: the angle between the true and the set normal, in [0, 180].
    pub angle_error_deg: f64,
    /// True tilt − set tilt (eq. 2.12), wrapped into [−180, 180); `None` where either
    /// slant is below [`TILT_UNDEFINED_SLANT_DEG`]. (True minus set, as the project's
    /// test vectors define it: a participant who under-rotates has a positive error.)
    pub tilt_error_deg: Option<f64>,
    /// True slant − set slant (eq. 2.13), in [−180, 180]: positive when the participant
    /// set the surface flatter (less slanted) than it is.
    pub slant_error_deg: f64,
}

impl ShapeScore {
    pub fn abs_tilt_error_deg(&self) -> Option<f64> {
        self.tilt_error_deg.map(f64::abs)
    }
    pub fn abs_slant_error_deg(&self) -> f64 {
        self.slant_error_deg.abs()
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct BadNormal(pub String);

impl std::error::Error for BadNormal {}

impl fmt::Display for BadNormal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

/// Checks a normal the participant set: finite, unit length, facing the viewer
/// (z ≥ 0: the gauge's needle may not point away).
pub fn check_user_normal(n: [f64; 3]) -> Result<[f64; 3], BadNormal> {
    if n.iter().any(|v| !v.is_finite()) {
        return Err(BadNormal(format!("the normal {n:?} has a non-finite component")));
    }
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    if !((len - 1.0).abs() <= UNIT_TOLERANCE) {
        return Err(BadNormal(format!("the normal {n:?} has length {len}, not 1")));
    }
    if n[2] < 0.0 {
        return Err(BadNormal(format!(
            "the normal {n:?} points away from the viewer (z < 0)"
        )));
    }
    Ok(n.map(|v| v / len))
}

/// Slant (eq. 2.13) and tilt (eq. 2.12) in degrees: the generator's definition, the
/// one the stored truth was computed with.
pub use diaphane_generator::slant_tilt_deg;

/// Wraps an angle difference into [−180, 180).
pub fn wrap_deg(d: f64) -> f64 {
    let w = (d + 180.0).rem_euclid(360.0) - 180.0;
    // rem_euclid of a value a rounding error below 360 can return 360.
    if w >= 180.0 { w - 360.0 } else { w }
}

/// Scores a gauge-figure trial. Both normals must be unit length (the truth comes from
/// the package, the user's from [`check_user_normal`]).
pub fn score_shape(truth: [f64; 3], user: [f64; 3]) -> ShapeScore {
    let dot = truth[0] * user[0] + truth[1] * user[1] + truth[2] * user[2];
    let cross = [
        truth[1] * user[2] - truth[2] * user[1],
        truth[2] * user[0] - truth[0] * user[2],
        truth[0] * user[1] - truth[1] * user[0],
    ];
    let sin = (cross[0] * cross[0] + cross[1] * cross[1] + cross[2] * cross[2]).sqrt();
    // Eq. 2.11, arccos(n_r · n_u), in its well-conditioned form atan2(|n_r × n_u|, n_r · n_u):
    // equal for unit vectors, but acos of a dot product a rounding error above 1 is NaN
    // and near 0° acos loses half the digits (two equal normals would score 8.5e-7°
    // instead of 0).
    let angle_error_deg = sin.atan2(dot).to_degrees();
    let (ts, tt) = slant_tilt_deg(truth);
    let (us, ut) = slant_tilt_deg(user);
    let tilt_error_deg = (ts >= TILT_UNDEFINED_SLANT_DEG && us >= TILT_UNDEFINED_SLANT_DEG).then(|| wrap_deg(tt - ut));
    ShapeScore {
        angle_error_deg,
        tilt_error_deg,
        slant_error_deg: ts - us,
    }
}

/// Thesis `depth-error`: 0 if the closer label was chosen, 1 if not.
pub fn depth_error(chosen_left: bool, closer_is_left: bool) -> u8 {
    u8::from(chosen_left != closer_is_left)
}

/// How typed text is compared with a label: Unicode NFC (so that a keyboard that sends
/// `z` + combining háček types the same `ž` as one that sends `ž`), surrounding
/// whitespace removed, runs of inner whitespace made one space, case folded (Unicode
/// lower case). The page applies the same rule (`web/static/answers.js`); both are tested
/// against `web/tests/answer-cases.json`.
pub fn normalise_text(s: &str) -> String {
    use unicode_normalization::UnicodeNormalization;
    let nfc: String = s.nfc().collect();
    nfc.split_whitespace().collect::<Vec<_>>().join(" ").to_lowercase()
}

/// Whether a typed answer may omit a label's diacritics (`zaba` for `žába`): a study
/// setting, on by default (docs/study-server.md says why).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TextComparison {
    pub forgive_diacritics: bool,
}

impl Default for TextComparison {
    fn default() -> Self {
        TextComparison {
            forgive_diacritics: true,
        }
    }
}

/// A normalised text as letters with the marks on each (NFD): `žába` is
/// `[(Some('z'), "\u{30c}"), (Some('a'), "\u{301}"), (Some('b'), ""), (Some('a'), "")]`.
/// Marks before any letter belong to a letter with no base (`None`).
fn letters_and_marks(s: &str) -> Vec<(Option<char>, String)> {
    use unicode_normalization::UnicodeNormalization;
    use unicode_normalization::char::is_combining_mark;
    let mut out: Vec<(Option<char>, String)> = Vec::new();
    for c in s.nfd() {
        if is_combining_mark(c) {
            match out.last_mut() {
                Some((_, marks)) => marks.push(c),
                None => out.push((None, c.to_string())),
            }
        } else {
            out.push((Some(c), String::new()));
        }
    }
    out
}

/// Whether `typed` reads as `label`: equal after [`normalise_text`], or, when
/// diacritics are forgiven, equal letter by letter where each typed letter carries
/// either no mark or exactly the label's marks. Omitting a mark is forgiven; a wrong or
/// an added one is not (`źába`, `tigér` are errors).
pub fn text_matches(typed: &str, label: &str, how: TextComparison) -> bool {
    let (t, l) = (normalise_text(typed), normalise_text(label));
    if t == l {
        return true;
    }
    if !how.forgive_diacritics {
        return false;
    }
    let (t, l) = (letters_and_marks(&t), letters_and_marks(&l));
    t.len() == l.len()
        && t.iter()
            .zip(&l)
            .all(|((tc, tm), (lc, lm))| tc == lc && (tm.is_empty() || tm == lm))
}

/// Thesis `text-error`: 0 if the label was retyped correctly ([`text_matches`]), 1 if
/// not.
pub fn text_error(typed: &str, label: &str, how: TextComparison) -> u8 {
    u8::from(!text_matches(typed, label, how))
}

/// Longest text answer kept, in characters.
pub const MAX_TEXT: usize = 256;

/// What the participant did in one trial, as the page posts it (the server keeps it as
/// JSON text beside the scores).
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TrialResponse {
    /// Shape: the unit normal the gauge was set to (view space, +z towards the viewer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub normal: Option<[f64; 3]>,
    /// Depth: which label the participant chose as closer.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub choice: Option<Side>,
    /// Text: what the participant typed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub text: Option<String>,
    /// Text: the participant answered "I can't read it" (instead of typing).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unreadable: Option<bool>,
    /// Browser timestamps (ms since the page's time origin) of the stimulus being painted
    /// and of the answer, for the record.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shown_at: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub answered_at: Option<f64>,
}

/// A trial's scores, computed from ground truth; a field is `None` where it does not
/// apply to the trial's part.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TrialScores {
    pub angle_error_deg: Option<f64>,
    pub tilt_error_deg: Option<f64>,
    pub slant_error_deg: Option<f64>,
    pub depth_error: Option<i64>,
    pub text_error: Option<i64>,
    /// Text trials: 1 when the participant said they could not read the label (then
    /// `text_error` is 1 too: the label was not read), 0 when they typed an answer.
    pub text_unreadable: Option<i64>,
}

/// A response that cannot be scored, and why (every one is the client's mistake).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BadResponse {
    #[error("{0}")]
    Normal(#[from] BadNormal),
    #[error("the text answer is longer than {MAX_TEXT} characters")]
    TextTooLong,
    /// Nothing typed: a participant who cannot read the label says so
    /// (`"unreadable": true`), which is scored as its own outcome.
    #[error("the text answer is empty; send \"unreadable\": true when the label cannot be read")]
    EmptyText,
    #[error("browser timestamps must be finite")]
    Timestamp,
    /// The answer's kind does not match the trial's part.
    #[error("a {part} trial is answered with exactly {expected}")]
    Kind { part: Part, expected: &'static str },
}

/// Scores `response` against the trial's `answer`, typed text compared with diacritics
/// forgiven (the default setting).
pub fn score(answer: &Answer, response: &TrialResponse) -> Result<TrialScores, BadResponse> {
    score_with(answer, response, TextComparison::default())
}

/// Scores `response` against the trial's `answer`: the one rule every trial is scored by.
pub fn score_with(answer: &Answer, response: &TrialResponse, text: TextComparison) -> Result<TrialScores, BadResponse> {
    if [response.shown_at, response.answered_at]
        .iter()
        .flatten()
        .any(|v| !v.is_finite())
    {
        return Err(BadResponse::Timestamp);
    }
    let r = response;
    let unreadable = r.unreadable.unwrap_or(false);
    if r.unreadable.is_some() && !matches!(answer, Answer::Text(_)) {
        return Err(kind_error(answer));
    }
    match (answer, r.normal, r.choice, &r.text) {
        (Answer::Normal(truth), Some(n), None, None) => {
            let s = score_shape(*truth, check_user_normal(n)?);
            Ok(TrialScores {
                angle_error_deg: Some(s.angle_error_deg),
                tilt_error_deg: s.tilt_error_deg,
                slant_error_deg: Some(s.slant_error_deg),
                ..TrialScores::default()
            })
        }
        (Answer::Closer(closer), None, Some(choice), None) => Ok(TrialScores {
            depth_error: Some(i64::from(depth_error(choice == Side::Left, *closer == Side::Left))),
            ..TrialScores::default()
        }),
        (Answer::Text(label), None, None, Some(typed)) if !unreadable => {
            if typed.chars().count() > MAX_TEXT {
                return Err(BadResponse::TextTooLong);
            }
            if normalise_text(typed).is_empty() {
                return Err(BadResponse::EmptyText);
            }
            Ok(TrialScores {
                text_error: Some(i64::from(text_error(typed, label, text))),
                text_unreadable: Some(0),
                ..TrialScores::default()
            })
        }
        (Answer::Text(_), None, None, None) if unreadable => Ok(TrialScores {
            text_error: Some(1),
            text_unreadable: Some(1),
            ..TrialScores::default()
        }),
        (answer, ..) => Err(kind_error(answer)),
    }
}

fn kind_error(answer: &Answer) -> BadResponse {
    let (part, expected) = match answer {
        Answer::Normal(_) => (Part::Shape, "`normal`"),
        Answer::Closer(_) => (Part::Depth, "`choice` (left or right)"),
        Answer::Text(_) => (Part::Text, "`text` (not empty), or `unreadable`: true"),
    };
    BadResponse::Kind { part, expected }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn unit(theta: f64, phi: f64) -> [f64; 3] {
        [theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()]
    }

    #[test]
    fn known_angles() {
        let z = [0.0, 0.0, 1.0];
        let x = [1.0, 0.0, 0.0];
        let s = score_shape(z, x);
        assert!((s.angle_error_deg - 90.0).abs() < 1e-12);
        assert!((s.slant_error_deg + 90.0).abs() < 1e-12, "true 0°, set 90°: −90°");
        // The truth faces the viewer: its tilt is undefined, so no tilt error.
        assert_eq!(s.tilt_error_deg, None);
        let a = unit(0.5, 170f64.to_radians());
        let b = unit(0.5, (-170f64).to_radians());
        // Tilts 170° and −170° are 20° apart, not 340° (true − set, wrapped).
        assert!((score_shape(a, b).tilt_error_deg.unwrap() + 20.0).abs() < 1e-9);
        assert!((score_shape(b, a).tilt_error_deg.unwrap() - 20.0).abs() < 1e-9);
    }

    #[test]
    fn equal_normals_score_zero_not_nan() {
        // A dot product that rounds above 1.
        let n = [0.6, 0.0, 0.8];
        let n2 = [0.6000000000000001, 0.0, 0.8];
        let s = score_shape(n, n2);
        // One ulp apart: a tiny angle, never NaN (acos(1.0000000000000002) is NaN).
        assert!(
            s.angle_error_deg >= 0.0 && s.angle_error_deg < 1e-12,
            "{}",
            s.angle_error_deg
        );
        assert_eq!(score_shape(n, n).angle_error_deg, 0.0);
        assert!(s.tilt_error_deg.unwrap().abs() < 1e-9);
        let opposite = score_shape([0.0, 0.0, 1.0], [0.0, 0.0, -1.0]);
        assert_eq!(opposite.angle_error_deg, 180.0);
    }

    #[test]
    fn wrapping_hits_its_edges() {
        assert_eq!(wrap_deg(180.0), -180.0);
        assert_eq!(wrap_deg(-180.0), -180.0);
        assert_eq!(wrap_deg(540.0), -180.0);
        assert_eq!(wrap_deg(359.0), -1.0);
        assert_eq!(wrap_deg(0.0), 0.0);
        assert!(wrap_deg(-1e-300) < 180.0);
        assert!((-180.0..180.0).contains(&wrap_deg(180.0 - 1e-13)));
    }

    #[test]
    fn user_normals_are_checked() {
        assert!(check_user_normal([0.0, 0.0, 1.0]).is_ok());
        assert!(check_user_normal([0.0, 0.0, 0.5]).unwrap_err().0.contains("length"));
        assert!(check_user_normal([0.0, 0.0, -1.0]).unwrap_err().0.contains("away"));
        assert!(
            check_user_normal([f64::NAN, 0.0, 1.0])
                .unwrap_err()
                .0
                .contains("non-finite")
        );
        assert!(check_user_normal([f64::INFINITY, 0.0, 0.0]).is_err());
        // The silhouette (z = 0) is allowed: the needle lies in the image plane.
        assert!(check_user_normal([1.0, 0.0, 0.0]).is_ok());
    }

    /// One row of `web/tests/answer-cases.json`, the table the page's rule passes too.
    #[derive(serde::Deserialize)]
    struct AnswerCase {
        typed: String,
        label: String,
        strict: bool,
        forgiving: bool,
        why: String,
    }

    #[test]
    fn typed_answers_follow_the_shared_table() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../web/tests/answer-cases.json");
        let text = std::fs::read_to_string(path).expect("the shared table");
        let cases: Vec<AnswerCase> = serde_json::from_str(&text).expect("the table parses");
        assert!(cases.len() >= 30, "{}", cases.len());
        for c in &cases {
            for (forgive, expected) in [(false, c.strict), (true, c.forgiving)] {
                let how = TextComparison {
                    forgive_diacritics: forgive,
                };
                assert_eq!(
                    text_matches(&c.typed, &c.label, how),
                    expected,
                    "{:?} for {:?} (forgiving {forgive}): {}",
                    c.typed,
                    c.label,
                    c.why
                );
            }
        }
    }

    #[test]
    fn depth_and_text_errors() {
        assert_eq!(depth_error(true, true), 0);
        assert_eq!(depth_error(false, true), 1);
        assert_eq!(depth_error(false, false), 0);
        let how = TextComparison::default();
        assert_eq!(text_error("  Tiger\t", "tiger", how), 0);
        assert_eq!(text_error("tigre", "tiger", how), 1);
        assert_eq!(text_error("", "tiger", how), 1);
        assert_eq!(text_error("ti ger", "tiger", how), 1);
        assert_eq!(normalise_text(" a \n  b "), "a b");
    }

    proptest! {
        #[test]
        fn scores_stay_in_their_ranges(t1 in 0.0f64..std::f64::consts::FRAC_PI_2, p1 in -3.2f64..3.2, t2 in 0.0f64..std::f64::consts::FRAC_PI_2, p2 in -3.2f64..3.2) {
            let (a, b) = (unit(t1, p1), unit(t2, p2));
            let s = score_shape(a, b);
            prop_assert!((0.0..=180.0).contains(&s.angle_error_deg));
            prop_assert!((-180.0..=180.0).contains(&s.slant_error_deg));
            if let Some(t) = s.tilt_error_deg {
                prop_assert!((-180.0..180.0).contains(&t));
            }
            // Symmetric angle, antisymmetric slant.
            let r = score_shape(b, a);
            prop_assert!((s.angle_error_deg - r.angle_error_deg).abs() < 1e-9);
            prop_assert!((s.slant_error_deg + r.slant_error_deg).abs() < 1e-9);
            // The angle between two normals is at least the difference of their slants.
            prop_assert!(s.angle_error_deg + 1e-7 >= s.abs_slant_error_deg());
            prop_assert_eq!(score_shape(a, a).angle_error_deg, 0.0);
            // And it is eq. 2.11 (arccos of the dot product) wherever acos is well-conditioned.
            let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
            if dot.abs() < 0.99 {
                prop_assert!((s.angle_error_deg - dot.acos().to_degrees()).abs() < 1e-9);
            }
        }

        #[test]
        fn wrap_lands_in_range_and_keeps_the_angle(d in -1e6f64..1e6) {
            let w = wrap_deg(d);
            prop_assert!((-180.0..180.0).contains(&w), "{} -> {}", d, w);
            let k = ((d - w) / 360.0).round();
            prop_assert!((d - w - 360.0 * k).abs() < 1e-6);
        }
    }

    #[test]
    fn score_is_the_one_rule_for_every_part() {
        let shape = Answer::Normal([0.0, 0.0, 1.0]);
        let set = TrialResponse {
            normal: Some([0.0, 0.0, 1.0]),
            ..Default::default()
        };
        let s = score(&shape, &set).unwrap();
        assert_eq!(s.angle_error_deg, Some(0.0));
        assert_eq!(s.tilt_error_deg, None, "tilt is undefined at slant 0");
        let depth = Answer::Closer(Side::Left);
        let chose = |c| TrialResponse {
            choice: Some(c),
            ..Default::default()
        };
        assert_eq!(score(&depth, &chose(Side::Left)).unwrap().depth_error, Some(0));
        assert_eq!(score(&depth, &chose(Side::Right)).unwrap().depth_error, Some(1));
        let text = Answer::Text("falcon".into());
        let typed = |t: &str| TrialResponse {
            text: Some(t.into()),
            ..Default::default()
        };
        assert_eq!(score(&text, &typed(" FALCON ")).unwrap().text_error, Some(0));
        assert_eq!(score(&text, &typed("wagon")).unwrap().text_error, Some(1));
        assert_eq!(
            score(&text, &typed(&"x".repeat(MAX_TEXT + 1))),
            Err(BadResponse::TextTooLong)
        );
        assert!(
            score(&text, &typed(&"é".repeat(MAX_TEXT))).is_ok(),
            "characters, not bytes"
        );
        // Nothing typed is refused; "I can't read it" is its own outcome, and comes alone.
        assert_eq!(score(&text, &typed("")), Err(BadResponse::EmptyText));
        assert_eq!(score(&text, &typed(" \t ")), Err(BadResponse::EmptyText));
        assert_eq!(score(&text, &typed("wagon")).unwrap().text_unreadable, Some(0));
        let cannot = |v: bool, text: Option<&str>| TrialResponse {
            unreadable: Some(v),
            text: text.map(str::to_string),
            ..Default::default()
        };
        let s = score(&text, &cannot(true, None)).unwrap();
        assert_eq!((s.text_error, s.text_unreadable), (Some(1), Some(1)));
        assert!(matches!(
            score(&text, &cannot(true, Some("falcon"))),
            Err(BadResponse::Kind { part: Part::Text, .. })
        ));
        assert_eq!(
            score(&text, &cannot(false, Some("falcon"))).unwrap().text_error,
            Some(0)
        );
        assert!(matches!(
            score(&text, &cannot(false, None)),
            Err(BadResponse::Kind { part: Part::Text, .. })
        ));
        assert!(matches!(
            score(
                &depth,
                &TrialResponse {
                    unreadable: Some(true),
                    choice: Some(Side::Left),
                    ..Default::default()
                }
            ),
            Err(BadResponse::Kind { part: Part::Depth, .. })
        ));
        // The wrong kind of answer, or two at once.
        assert!(matches!(
            score(&shape, &chose(Side::Left)),
            Err(BadResponse::Kind { part: Part::Shape, .. })
        ));
        let both = TrialResponse {
            normal: Some([0.0, 0.0, 1.0]),
            choice: Some(Side::Left),
            ..Default::default()
        };
        assert!(matches!(
            score(&depth, &both),
            Err(BadResponse::Kind { part: Part::Depth, .. })
        ));
        assert!(matches!(
            score(&text, &TrialResponse::default()),
            Err(BadResponse::Kind { part: Part::Text, .. })
        ));
        // A normal that is not one, and timestamps that are not numbers.
        let long = TrialResponse {
            normal: Some([0.0, 0.0, 2.0]),
            ..Default::default()
        };
        assert!(matches!(score(&shape, &long), Err(BadResponse::Normal(_))));
        let nan = TrialResponse {
            shown_at: Some(f64::NAN),
            ..set.clone()
        };
        assert_eq!(score(&shape, &nan), Err(BadResponse::Timestamp));
    }
}
