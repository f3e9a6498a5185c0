//! `diaphane bench analysis`: the statistics of a large study, from memory (as the
//! dashboard computes them) and from `trials.csv` (as `analyze` reads it), and what the
//! exclusion rules add to `analyze`'s time.

use diaphane_study::Var;
use diaphane_study::analysis::{
    Dataset, ExcludedNames, Observation, Options, VARIABLES, read_csv, read_csv_bytes_without,
};
use diaphane_study::quality::{self, ExclusionRules};

/// The synthetic study's data-quality signals: this share of trials is hidden for up to
/// 0.9 s, about 72 % of those (≥ 250 ms) long enough to spoil the time; each participant answers two
/// attention checks (extra rows, as a package adds them), this share of them failed.
const HIDDEN_SHARE: f64 = 0.03;
const FAILED_CHECK_SHARE: f64 = 0.05;
/// The rules timed: one failed check, or more than this hidden in all.
const HIDDEN_CEILING_MS: f64 = 3000.0;

/// `diaphane bench analysis`: the time to summarise `trials` synthetic trials (four
/// methods, four models, the three parts, 40 trials per participant, values like a real
/// study's) from memory, as the dashboard does, and from a `trials.csv`, as `analyze`
/// does. A markdown report; nothing is asserted.
pub fn bench(trials: usize) -> anyhow::Result<String> {
    use std::time::Instant;
    let methods = ["classic", "ghosting", "labels-over", "opaque"];
    let models = ["adk", "adr1", "gramicidin", "hiv-protease"];
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut uniform = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64) / ((1u64 << 53) as f64)
    };
    let mut observations = Vec::with_capacity(trials);
    // Per trial: hidden ms, and whether that spoilt its time. Per participant: how their
    // two checks went, and whom the rules must name (computed here, independently).
    let mut hidden = Vec::with_capacity(trials);
    let mut checks_failed: Vec<[bool; 2]> = Vec::new();
    let mut named = std::collections::BTreeSet::new();
    let mut hidden_sum = 0.0;
    for i in 0..trials {
        let participant = i / 40;
        let method = methods[participant % 4];
        let part = match i % 40 {
            0..=15 => "shape",
            16..=31 => "depth",
            _ => "text",
        };
        let mut o = Observation {
            participant: participant.to_string(),
            method: method.into(),
            model: models[(i / 10) % 4].into(),
            part: part.into(),
            values: [None; VARIABLES.len()],
        };
        let time = 800.0 + 4000.0 * uniform() * uniform();
        let away = if uniform() < HIDDEN_SHARE {
            (900.0 * uniform()).round()
        } else {
            0.0
        };
        let invalid = away >= quality::TIMING_INVALID_HIDDEN_MS;
        hidden.push((away, invalid));
        // A spoilt time is in no statistic, in memory as from the CSV.
        o.values[Var::Time.index()] = (!invalid).then_some(time);
        hidden_sum += away;
        if i % 40 == 39 || i + 1 == trials {
            let failed = [uniform() < FAILED_CHECK_SHARE, uniform() < FAILED_CHECK_SHARE];
            if failed.contains(&true) || hidden_sum > HIDDEN_CEILING_MS {
                named.insert(participant.to_string());
            }
            checks_failed.push(failed);
            hidden_sum = 0.0;
        }
        match part {
            "shape" => {
                let angle = 40.0 * uniform();
                let tilt = 60.0 * (uniform() - 0.5);
                let slant = 30.0 * (uniform() - 0.5);
                o.values[Var::AngleError.index()] = Some(angle);
                o.values[Var::AbsTiltError.index()] = Some(tilt.abs());
                o.values[Var::AbsSlantError.index()] = Some(slant.abs());
                o.values[Var::TiltError.index()] = Some(tilt);
                o.values[Var::SlantError.index()] = Some(slant);
            }
            "depth" => o.values[Var::DepthError.index()] = Some(f64::from(uniform() < 0.2)),
            _ => o.values[Var::TextError.index()] = Some(f64::from(uniform() < 0.05)),
        }
        observations.push(o);
    }
    let start = Instant::now();
    let mut data = Dataset::new(false);
    for o in &observations {
        data.add(o)?;
    }
    let add_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let report = data.report(&Options::default())?;
    let report_s = start.elapsed().as_secs_f64();
    let start = Instant::now();
    let mut by_model = Dataset::new(true);
    for o in &observations {
        by_model.add(o)?;
    }
    by_model.report(&Options {
        by_model: true,
        ..Default::default()
    })?;
    let by_model_s = start.elapsed().as_secs_f64();
    // The same trials as CSV (the columns analyze reads, the data-quality ones
    // included), then read back; each participant's two checks follow their trials.
    let mut csv = String::from(
        "participant,method,model,part,practice,excluded,attention_check,attention_failed,timing_invalid,hidden_ms,focus_losses,",
    );
    csv.push_str(&VARIABLES.map(|v| v.name).join(","));
    csv.push_str("\r\n");
    let empty_values = ",".repeat(VARIABLES.len() - 1);
    for (i, (o, (away, invalid))) in observations.iter().zip(&hidden).enumerate() {
        let mut values: Vec<String> = o
            .values
            .iter()
            .map(|v| v.map(|x| x.to_string()).unwrap_or_default())
            .collect();
        if *invalid {
            // The export keeps a spoilt time; the flag leaves it out.
            values[Var::Time.index()] = "1000".into();
        }
        csv.push_str(&format!(
            "{},{},{},{},0,0,0,,{},{away},{},{}\r\n",
            o.participant,
            o.method,
            o.model,
            o.part,
            u8::from(*invalid),
            u8::from(*away > 0.0),
            values.join(",")
        ));
        if i % 40 == 39 || i + 1 == observations.len() {
            for (part, failed) in ["shape", "depth"].into_iter().zip(checks_failed[i / 40]) {
                csv.push_str(&format!(
                    "{},{},{},{part},0,0,1,{},0,0,0,{empty_values}\r\n",
                    o.participant,
                    o.method,
                    o.model,
                    u8::from(failed)
                ));
            }
        }
    }
    let start = Instant::now();
    let from_csv = read_csv(csv.as_bytes(), false)?.report(&Options::default())?;
    let csv_s = start.elapsed().as_secs_f64();
    if from_csv != report {
        anyhow::bail!("the CSV gave other numbers than memory");
    }
    // analyze --exclusion-rules: the signals and the rules' preview, then the read that
    // leaves the named participants out; against the baseline, the same read and report
    // without rules. The machine is noisy: each is the median of five, interleaved.
    let rules = ExclusionRules {
        failed_checks_at_least: Some(1),
        hidden_above_ms: Some(HIDDEN_CEILING_MS),
        ..Default::default()
    };
    let (mut plain, mut signalling, mut without) = (Vec::new(), Vec::new(), Vec::new());
    let (mut signals, mut names, mut kept) = (Vec::new(), std::collections::BTreeSet::new(), None);
    for _ in 0..5 {
        let start = Instant::now();
        read_csv_bytes_without(csv.as_bytes(), false, &ExcludedNames::default())?.report(&Options::default())?;
        plain.push(start.elapsed().as_secs_f64());
        let start = Instant::now();
        signals = quality::signals_from_csv(csv.as_bytes(), None)?;
        let preview = quality::preview(&rules, &signals, [0, 0]);
        signalling.push(start.elapsed().as_secs_f64());
        names = preview.excluded.iter().map(|(who, _)| who.clone()).collect();
        let left_out: ExcludedNames = names.iter().map(|n: &String| n.as_bytes().to_vec()).collect();
        let start = Instant::now();
        kept = Some(read_csv_bytes_without(csv.as_bytes(), false, &left_out)?.report(&Options::default())?);
        without.push(start.elapsed().as_secs_f64());
    }
    let [plain_s, signals_s, without_s] = [plain, signalling, without].map(|mut v| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    if names != named {
        anyhow::bail!(
            "the rules named {} participants, the generator {}",
            names.len(),
            named.len()
        );
    }
    let kept = kept.expect("five runs");
    if !names.is_empty() && kept == report {
        anyhow::bail!("leaving {} participants out changed nothing", names.len());
    }
    Ok(format!(
        "| trials | gather (Dataset::add) | statistics (report) | with per-model summaries | from trials.csv ({:.0} MiB: read + report) |\n|---:|---:|---:|---:|---:|\n| {trials} | {:.0} ms | {:.0} ms | {:.0} ms | {:.0} ms |\n\n\
         With exclusion rules (`analyze --exclusion-rules`: failed checks ≥ 1, hidden > {HIDDEN_CEILING_MS:.0} ms; they name {} of {} participants), medians of five:\n\n\
         | without rules: read + report | signals + preview (`signals_from_csv`, `preview`) | read without them + report | with rules, in all | ÷ without rules |\n|---:|---:|---:|---:|---:|\n\
         | {:.0} ms | {:.0} ms | {:.0} ms | {:.0} ms | {:.2}× |\n\n\
         {} summaries, {} comparisons, {} omnibus tests. Machine: {} logical CPUs, {} build. Command: `diaphane bench analysis --trials {trials}`.",
        csv.len() as f64 / (1 << 20) as f64,
        add_s * 1e3,
        report_s * 1e3,
        by_model_s * 1e3,
        csv_s * 1e3,
        names.len(),
        signals.len(),
        plain_s * 1e3,
        signals_s * 1e3,
        without_s * 1e3,
        (signals_s + without_s) * 1e3,
        (signals_s + without_s) / plain_s,
        report.summaries.len(),
        report.comparisons.len(),
        report.omnibus.len(),
        std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
        if cfg!(debug_assertions) {
            "a dev-profile (opt-level 1)"
        } else {
            "a release"
        }
    ))
}
