//! The quality signals of an exported study, read back from `trials.csv` and
//! `participants.csv` for `diaphane analyze`.

use super::*;
use crate::columns::{self, participants, trials};

/// Every participant's signals from `trials.csv` (as `diaphane export trials` writes it)
/// and, for the screen rule, `participants.csv` (its `smallest_screen_*` columns, else
/// the screen at consent): what `diaphane analyze --exclusion-rules` evaluates, the same
/// signals the dashboard gathers from the database.
pub fn signals_from_csv(trials: &[u8], participants: Option<&[u8]>) -> Result<Vec<ParticipantSignals>, BadSignal> {
    let mut acc = QualityAccumulator::new();
    let mut reader = csv::ReaderBuilder::new().flexible(false).from_reader(trials);
    let headers = reader
        .headers()
        .map_err(|e| BadSignal(format!("trials.csv: {e}")))?
        .clone();
    let need = |name: &str| {
        columns::position(&headers, name).ok_or_else(|| BadSignal(format!("trials.csv has no {name} column")))
    };
    let (who, part, time) = (
        need(trials::PARTICIPANT.name)?,
        need(trials::PART.name)?,
        need(trials::TIME_MS.name)?,
    );
    let [
        practice,
        check,
        failed,
        angle,
        depth,
        hidden,
        losses,
        invalid,
        exits,
        pilot,
    ] = [
        trials::PRACTICE.name,
        trials::ATTENTION_CHECK.name,
        trials::ATTENTION_FAILED.name,
        trials::ANGLE_ERROR_DEG.name,
        trials::DEPTH_ERROR.name,
        trials::HIDDEN_MS.name,
        trials::FOCUS_LOSSES.name,
        trials::TIMING_INVALID.name,
        trials::FULLSCREEN_EXITS.name,
        trials::PILOT.name,
    ]
    .map(|n| columns::position(&headers, n));
    let mut record = csv::StringRecord::new();
    let mut line = 1u64;
    loop {
        match reader.read_record(&mut record) {
            Ok(true) => line += 1,
            Ok(false) => break,
            Err(e) => return Err(BadSignal(format!("trials.csv line {}: {e}", line + 1))),
        }
        let bad = |what: &str| BadSignal(format!("trials.csv line {line}: {what}"));
        let cell = |c: Option<usize>| c.and_then(|c| record.get(c)).map(str::trim).filter(|v| !v.is_empty());
        let number = |c: Option<usize>, name: &str| -> Result<Option<f64>, BadSignal> {
            cell(c)
                .map(|v| {
                    v.parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| bad(&format!("{name} is not a number: {v:?}")))
                })
                .transpose()
        };
        let flag = |c: Option<usize>, name: &str| -> Result<bool, BadSignal> {
            match cell(c) {
                None | Some("0") => Ok(false),
                Some("1") => Ok(true),
                Some(v) => Err(bad(&format!("{name} must be 0 or 1, got {v:?}"))),
            }
        };
        let count = |c: Option<usize>, name: &str| -> Result<Option<u32>, BadSignal> {
            cell(c)
                .map(|v| {
                    v.parse::<u32>()
                        .map_err(|_| bad(&format!("{name} is not a count: {v:?}")))
                })
                .transpose()
        };
        // Pilot runs (in an export that includes them) are no participants.
        if flag(pilot, trials::PILOT.name)? {
            continue;
        }
        let p = Part::parse(cell(Some(part)).unwrap_or("")).ok_or_else(|| bad("part is not shape, depth or text"))?;
        let attention_check = flag(check, trials::ATTENTION_CHECK.name)?;
        let failed = if !attention_check {
            None
        } else if failed.is_some() && cell(failed).is_some() {
            Some(flag(failed, trials::ATTENTION_FAILED.name)?)
        } else {
            attention_failed_values(
                p,
                number(angle, trials::ANGLE_ERROR_DEG.name)?,
                number(depth, trials::DEPTH_ERROR.name)?,
            )
        };
        acc.trial(
            cell(Some(who)).unwrap_or(""),
            &TrialQuality {
                practice: flag(practice, trials::PRACTICE.name)?,
                attention_check,
                failed,
                time_ms: number(Some(time), trials::TIME_MS.name)?.unwrap_or(f64::NAN),
                hidden_ms: number(hidden, trials::HIDDEN_MS.name)?,
                focus_losses: count(losses, trials::FOCUS_LOSSES.name)?,
                timing_invalid: flag(invalid, trials::TIMING_INVALID.name)?,
                fullscreen_exits: count(exits, trials::FULLSCREEN_EXITS.name)?,
            },
        );
    }
    if let Some(bytes) = participants {
        let mut reader = csv::ReaderBuilder::new().from_reader(bytes);
        let h = reader
            .headers()
            .map_err(|e| BadSignal(format!("participants.csv: {e}")))?
            .clone();
        let who = columns::position(&h, participants::PARTICIPANT.name)
            .ok_or_else(|| BadSignal("participants.csv has no participant column".into()))?;
        let (w, hh) = match (
            columns::position(&h, participants::SMALLEST_SCREEN_WIDTH.name),
            columns::position(&h, participants::SMALLEST_SCREEN_HEIGHT.name),
        ) {
            (Some(w), Some(hh)) => (w, hh),
            _ => match (
                columns::position(&h, participants::SCREEN_WIDTH.name),
                columns::position(&h, participants::SCREEN_HEIGHT.name),
            ) {
                (Some(w), Some(hh)) => (w, hh),
                _ => {
                    return Err(BadSignal(
                        "participants.csv has no screen_width and screen_height columns".into(),
                    ));
                }
            },
        };
        for (i, r) in reader.records().enumerate() {
            let r = r.map_err(|e| BadSignal(format!("participants.csv line {}: {e}", i + 2)))?;
            let id = r.get(who).unwrap_or("").trim();
            acc.participant(id);
            let px = |c: usize| {
                r.get(c)
                    .map(str::trim)
                    .filter(|v| !v.is_empty())
                    .map(|v| v.parse::<u32>())
            };
            match (px(w), px(hh)) {
                (Some(Ok(w)), Some(Ok(h))) => acc.screen(id, w, h),
                (None, None) => {}
                _ => {
                    return Err(BadSignal(format!(
                        "participants.csv line {}: a screen side is not whole pixels",
                        i + 2
                    )));
                }
            }
        }
    }
    Ok(acc.finish())
}

/// The participants of `participants.csv` an experimenter restored after an exclusion
/// (`kept_despite_rules` = 1): the dashboard's rules leave them alone, and so does
/// `analyze`. A file without the column (an export from before it) keeps nobody.
pub fn kept_from_csv(participants: &[u8]) -> Result<BTreeSet<String>, BadSignal> {
    let mut reader = csv::ReaderBuilder::new().from_reader(participants);
    let h = reader
        .headers()
        .map_err(|e| BadSignal(format!("participants.csv: {e}")))?
        .clone();
    let column = |name: &str| columns::position(&h, name);
    let (Some(who), Some(kept)) = (
        column(participants::PARTICIPANT.name),
        column(participants::KEPT_DESPITE_RULES.name),
    ) else {
        return Ok(BTreeSet::new());
    };
    // One excluded (by a person, after the restore) is out whatever the flag says.
    let state = column(participants::STATE.name);
    let mut out = BTreeSet::new();
    for (i, r) in reader.records().enumerate() {
        let r = r.map_err(|e| BadSignal(format!("participants.csv line {}: {e}", i + 2)))?;
        match r.get(kept).map(str::trim) {
            None | Some("" | "0") => {}
            Some("1") if state.and_then(|c| r.get(c)).map(str::trim) == Some(participants::EXCLUDED) => {}
            Some("1") => {
                out.insert(r.get(who).unwrap_or("").trim().to_string());
            }
            Some(v) => {
                return Err(BadSignal(format!(
                    "participants.csv line {}: kept_despite_rules must be 0 or 1, got {v:?}",
                    i + 2
                )));
            }
        }
    }
    Ok(out)
}
