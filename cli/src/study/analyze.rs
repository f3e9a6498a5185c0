//! `diaphane analyze`: the report of an exported `trials.csv`, and the Latin square.

use super::*;

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum RateIntervalArg {
    AdjustedWald,
    Wilson,
    ClopperPearson,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum AnalyzeFormat {
    Json,
    Table,
}

#[derive(Clone, Copy, clap::ValueEnum)]
pub(crate) enum UnitArg {
    Participant,
    Trial,
}

#[derive(Args)]
pub struct AnalyzeArgs {
    pub(crate) file: PathBuf,
    #[arg(long, default_value_t = 0.95)]
    pub(crate) confidence: f64,
    #[arg(long, value_enum, default_value_t = RateIntervalArg::AdjustedWald)]
    pub(crate) rate_interval: RateIntervalArg,
    /// Also summarise per model.
    #[arg(long)]
    pub(crate) by_model: bool,
    /// What one observation is: `participant` (each participant's mean, geometric mean
    /// or proportion; the design's independent unit) or `trial` (every trial counted as
    /// independent, as the thesis analysed it).
    #[arg(long, value_enum, default_value_t = UnitArg::Participant)]
    pub(crate) unit: UnitArg,
    #[arg(long, value_enum, default_value_t = AnalyzeFormat::Table)]
    pub(crate) format: AnalyzeFormat,
    /// Exclusion rules, as the study's settings store them: JSON text, or a file that
    /// holds it, e.g. '{"failed_checks_at_least":1,"median_time_below_ms":500}'. The
    /// participants they name are left out, and the counts reported.
    #[arg(long, value_name = "JSON|FILE")]
    pub(crate) exclusion_rules: Option<String>,
    /// `participants.csv` of the same study: the screen rule reads its screens, and a
    /// participant an experimenter restored (`kept_despite_rules`) stays in.
    #[arg(long, value_name = "FILE")]
    pub(crate) participants: Option<PathBuf>,
    /// The study's minimum screen, WIDTHxHEIGHT (the screen rule's minimum).
    #[arg(long, value_parser = parse_screen, value_name = "WxH")]
    pub(crate) min_screen: Option<[i64; 2]>,
}

/// The rules of `--exclusion-rules`: JSON text, or the file that holds it.
pub(crate) fn exclusion_rules(arg: &str) -> Result<ExclusionRules> {
    let text = if arg.trim_start().starts_with('{') {
        arg.to_string()
    } else {
        std::fs::read_to_string(arg).with_context(|| format!("reading the exclusion rules from {arg}"))?
    };
    Ok(ExclusionRules::from_json(&text)?)
}

pub fn analyze(a: AnalyzeArgs) -> Result<()> {
    // Whole: the reader splits a large file between two threads.
    let input = std::fs::read(&a.file).with_context(|| format!("reading {}", a.file.display()))?;
    let mut exclusions = None;
    let mut left_out = analysis::ExcludedNames::default();
    if let Some(arg) = &a.exclusion_rules {
        let rules = exclusion_rules(arg)?;
        if rules.screen_below_minimum && (a.participants.is_none() || a.min_screen.is_none()) {
            bail!(
                "the screen rule needs --participants participants.csv (the screens) and --min-screen WxH (the study's minimum)"
            );
        }
        let people = a
            .participants
            .as_ref()
            .map(|p| std::fs::read(p).with_context(|| format!("reading {}", p.display())))
            .transpose()?;
        let signals =
            quality::signals_from_csv(&input, people.as_deref()).with_context(|| format!("in {}", a.file.display()))?;
        let min = a
            .min_screen
            .unwrap_or([0, 0])
            .map(|v| v.clamp(0, i64::from(u32::MAX)) as u32);
        let preview = quality::preview(&rules, &signals, min);
        // As on the dashboard: a participant an experimenter restored stays in.
        let kept = match &people {
            Some(bytes) => quality::kept_from_csv(bytes)
                .with_context(|| format!("in {}", a.participants.as_ref().expect("read above").display()))?,
            None => {
                eprintln!(
                    "note: without --participants participants.csv, analyze cannot see whom an experimenter \
                     restored (kept_despite_rules): the rules leave out everyone they name"
                );
                Default::default()
            }
        };
        let (out, restored) = preview.left_out_and_kept(|who| kept.contains(who));
        left_out.extend(out.iter().map(|who| who.as_bytes().to_vec()));
        let out: Vec<String> = out.into_iter().map(String::from).collect();
        let restored: Vec<String> = restored.into_iter().map(String::from).collect();
        exclusions = Some((rules, preview, restored, out));
    }
    let data = analysis::read_csv_bytes_without(&input, a.by_model, &left_out)
        .with_context(|| format!("in {}", a.file.display()))?;
    let options = Options {
        confidence: a.confidence,
        rate_interval: match a.rate_interval {
            RateIntervalArg::AdjustedWald => RateInterval::AdjustedWald,
            RateIntervalArg::Wilson => RateInterval::Wilson,
            RateIntervalArg::ClopperPearson => RateInterval::ClopperPearson,
        },
        by_model: a.by_model,
        unit: match a.unit {
            UnitArg::Participant => Unit::Participant,
            UnitArg::Trial => Unit::Trial,
        },
    };
    let report = data.report(&options)?;
    match a.format {
        AnalyzeFormat::Json => {
            let mut json = serde_json::to_value(&report)?;
            if let (Some((rules, preview, kept, out)), Some(map)) = (&exclusions, json.as_object_mut()) {
                map.insert(
                    "exclusions".into(),
                    // `excluded`/`per_rule`: whom the rules name; `left_out`: those of
                    // them the statistics leave out (all but the kept).
                    serde_json::json!({ "rules": rules, "participants": preview.participants,
                        "excluded": preview.excluded, "per_rule": preview.per_rule,
                        "kept_despite_rules": kept, "left_out": out }),
                );
            }
            println!("{}", serde_json::to_string_pretty(&json)?)
        }
        AnalyzeFormat::Table => {
            if let Some((rules, preview, kept, _)) = &exclusions {
                println!("Exclusion rules: {}", rules.describe().join("; "));
                println!(
                    "  {} of {} participants named by the rules, {} of them left out below{}; per rule:",
                    preview.excluded.len(),
                    preview.participants,
                    preview.excluded.len() - kept.len(),
                    if kept.is_empty() {
                        String::new()
                    } else {
                        format!(" ({} kept: restored by an experimenter)", kept.len())
                    }
                );
                for (rule, n) in &preview.per_rule {
                    println!("    {:<28} {n}", rule.name());
                }
                for (who, hits) in &preview.excluded {
                    let note = if kept.contains(who) {
                        " (kept: restored by an experimenter)"
                    } else {
                        ""
                    };
                    println!("  participant {who}: {}{note}", ExclusionRules::reason(hits));
                }
                println!();
            }
            print!("{}", report.table())
        }
    }
    Ok(())
}

pub fn latin_square(n: usize) -> Result<()> {
    println!(
        "{}",
        serde_json::to_string(&diaphane_study::design::williams_one_based(n)?)?
    );
    Ok(())
}
