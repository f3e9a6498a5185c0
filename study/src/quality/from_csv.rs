//! The quality signals of an exported study, read back from `trials.csv` and
//! `participants.csv` for `diaphane analyze`.

use super::*;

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
    let column = |h: &csv::StringRecord, name: &str| h.iter().position(|c| c.trim_start_matches('\u{feff}') == name);
    let need = |name: &str| column(&headers, name).ok_or_else(|| BadSignal(format!("trials.csv has no {name} column")));
    let (who, part, time) = (need("participant")?, need("part")?, need("time_ms")?);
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
        "practice",
        "attention_check",
        "attention_failed",
        "angle_error_deg",
        "depth_error",
        "hidden_ms",
        "focus_losses",
        "timing_invalid",
        "fullscreen_exits",
        "pilot",
    ]
    .map(|n| column(&headers, n));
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
        if flag(pilot, "pilot")? {
            continue;
        }
        let p = Part::parse(cell(Some(part)).unwrap_or("")).ok_or_else(|| bad("part is not shape, depth or text"))?;
        let attention_check = flag(check, "attention_check")?;
        let failed = if !attention_check {
            None
        } else if failed.is_some() && cell(failed).is_some() {
            Some(flag(failed, "attention_failed")?)
        } else {
            attention_failed_values(p, number(angle, "angle_error_deg")?, number(depth, "depth_error")?)
        };
        acc.trial(
            cell(Some(who)).unwrap_or(""),
            &TrialQuality {
                practice: flag(practice, "practice")?,
                attention_check,
                failed,
                time_ms: number(Some(time), "time_ms")?.unwrap_or(f64::NAN),
                hidden_ms: number(hidden, "hidden_ms")?,
                focus_losses: count(losses, "focus_losses")?,
                timing_invalid: flag(invalid, "timing_invalid")?,
                fullscreen_exits: count(exits, "fullscreen_exits")?,
            },
        );
    }
    if let Some(bytes) = participants {
        let mut reader = csv::ReaderBuilder::new().from_reader(bytes);
        let h = reader
            .headers()
            .map_err(|e| BadSignal(format!("participants.csv: {e}")))?
            .clone();
        let who =
            column(&h, "participant").ok_or_else(|| BadSignal("participants.csv has no participant column".into()))?;
        let (w, hh) = match (
            column(&h, "smallest_screen_width"),
            column(&h, "smallest_screen_height"),
        ) {
            (Some(w), Some(hh)) => (w, hh),
            _ => match (column(&h, "screen_width"), column(&h, "screen_height")) {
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
    let column = |name: &str| h.iter().position(|c| c.trim_start_matches('\u{feff}') == name);
    let (Some(who), Some(kept)) = (column("participant"), column("kept_despite_rules")) else {
        return Ok(BTreeSet::new());
    };
    // One excluded (by a person, after the restore) is out whatever the flag says.
    let state = column("state");
    let mut out = BTreeSet::new();
    for (i, r) in reader.records().enumerate() {
        let r = r.map_err(|e| BadSignal(format!("participants.csv line {}: {e}", i + 2)))?;
        match r.get(kept).map(str::trim) {
            None | Some("" | "0") => {}
            Some("1") if state.and_then(|c| r.get(c)).map(str::trim) == Some("excluded") => {}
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
