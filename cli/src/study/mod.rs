//! `generate`, `study …`, `export …`, `analyze`, `latin-square`.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use diaphane_generator::{Recipe, StudyPackage, Task};
use diaphane_renderer::ModelRoot;
use diaphane_server::export::{ExportOptions, Table, export_to};
use diaphane_server::package::{read_package, verify_against_models, write_package};
use diaphane_server::store::{ErasureReason, Holds, Selector, Store, StudySettings, StudyStatus, unix_now};
use diaphane_server::worker::{Progress, prerender};
use diaphane_study::analysis::{self, Options, Unit};
use diaphane_study::plan;
use diaphane_study::quality::{self, ExclusionRules};
use diaphane_study::stats::RateInterval;

use crate::render::RenderTarget;
use crate::serve::engine_choice;

mod analyze;
mod export;

pub use analyze::*;
pub use export::*;

#[derive(Args)]
pub struct GenerateArgs {
    /// A recipe file (JSON, see docs/generator.md) instead of the flags below.
    #[arg(long, conflicts_with_all = ["models", "views", "gauges", "label_pairs", "seed", "size", "slug", "title", "practice_model"])]
    recipe: Option<PathBuf>,
    /// OBJ file relative to --model-root; repeat (or separate by commas) for several.
    #[arg(long = "model", value_delimiter = ',')]
    models: Vec<String>,
    /// Views per model.
    #[arg(long)]
    views: Option<u32>,
    /// Gauge points per shape scene.
    #[arg(long)]
    gauges: Option<u32>,
    /// Depth scenes (label pairs) per model and view.
    #[arg(long)]
    label_pairs: Option<u32>,
    #[arg(long)]
    seed: Option<u64>,
    /// Side of the square stimuli, in pixels.
    #[arg(long)]
    size: Option<u32>,
    #[arg(long)]
    slug: Option<String>,
    #[arg(long)]
    title: Option<String>,
    /// Model of the practice scenes (default: the first model, from another view).
    #[arg(long)]
    practice_model: Option<String>,
    /// Emit the scenes that are fair and list the others under `skipped`.
    #[arg(long)]
    skip_unfair: bool,
    #[command(flatten)]
    output: PackageOutput,
}

/// Where and how a package is written (`generate`, `study export`).
#[derive(Args)]
pub struct PackageOutput {
    #[arg(long)]
    out: PathBuf,
    /// Also render every scene in every method (the 2.5D export) into the package.
    #[arg(long)]
    images: bool,
    /// Replace an existing package in --out.
    #[arg(long)]
    force: bool,
    #[command(flatten)]
    target: RenderTarget,
}

impl PackageOutput {
    fn write(&self, package: &mut StudyPackage) -> Result<PathBuf> {
        let engine = if self.images { Some(self.target.engine()?) } else { None };
        Ok(write_package(
            &self.out,
            package,
            engine.as_ref(),
            &self.target.models(),
            self.force,
        )?)
    }
}

impl GenerateArgs {
    /// The recipe: the file, or one made of the flags.
    fn recipe(&self) -> Result<Recipe> {
        if let Some(path) = &self.recipe {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let mut r = Recipe::from_json(&text).with_context(|| format!("in {}", path.display()))?;
            r.skip_unfair |= self.skip_unfair;
            return Ok(r);
        }
        if self.models.is_empty() {
            bail!("name a model with --model models/X.obj (or give --recipe FILE)");
        }
        let mut doc = serde_json::json!({ "models": self.models, "skip_unfair": self.skip_unfair });
        let o = doc.as_object_mut().expect("an object");
        let mut set = |k: &str, v: Option<serde_json::Value>| {
            if let Some(v) = v {
                o.insert(k.into(), v);
            }
        };
        set("views", self.views.map(Into::into));
        set("gauges", self.gauges.map(Into::into));
        set("label_pairs", self.label_pairs.map(Into::into));
        set("seed", self.seed.map(Into::into));
        set("size", self.size.map(|v| serde_json::json!([v, v])));
        set("slug", self.slug.clone().map(Into::into));
        set("title", self.title.clone().map(Into::into));
        set("practice_model", self.practice_model.clone().map(Into::into));
        Ok(Recipe::from_json(&doc.to_string())?)
    }
}

pub fn generate(a: GenerateArgs) -> Result<()> {
    let mut package = diaphane_generator::generate(&a.recipe()?, &a.output.target.models())?;
    let path = a.output.write(&mut package)?;
    let count = |t: Task| {
        package
            .scenes
            .iter()
            .filter(|s| s.task == t && !s.practice && !s.attention_check)
            .count()
    };
    println!(
        "{}: {} shape scenes ({} gauge points), {} depth scenes, {} text trials ({} text task, {} scenes of its own), {} practice scenes, {} attention checks{}",
        path.display(),
        count(Task::Shape),
        package
            .scenes
            .iter()
            .filter(|s| !s.attention_check)
            .map(|s| s.truth.gauges.len())
            .sum::<usize>(),
        count(Task::Depth),
        package.text_trials.iter().filter(|t| !t.practice).count(),
        package.generator.recipe.text_task().as_str(),
        count(Task::Text),
        package.scenes.iter().filter(|s| s.practice).count(),
        package.scenes.iter().filter(|s| s.attention_check).count(),
        if a.output.images {
            format!(", {} images", package.scenes.len() * package.methods.len())
        } else {
            String::new()
        }
    );
    for r in &package.skipped {
        eprintln!("skipped {}: {}", r.scene, r.reason);
    }
    Ok(())
}

#[derive(Subcommand)]
pub enum StudyCommand {
    /// Create a study from a package (its directory or its study.json). Every scene
    /// is checked again against the models on disk, which must be the ones the
    /// package was made from.
    Import {
        package: PathBuf,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        /// A study with the package's slug exists already: leave it and succeed (when
        /// it holds this very package) instead of failing.
        #[arg(long)]
        skip_existing: bool,
    },
    /// How every label of a package looks in every method's stimulus, against what the
    /// thesis demands there (readable, crossing the surface, hidden): a table, or JSON
    /// with --json. Reads no database; exits 1 when a label fails its demand.
    Audit {
        package: PathBuf,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Write a study's package (study.json; with --images, every stimulus too).
    Export {
        slug: String,
        #[command(flatten)]
        output: PackageOutput,
    },
    /// The studies in the database.
    List,
    /// The study's design: models, methods, the Latin square, the parts with their
    /// repetition counts (trials per participant), the cells' fill, its settings.
    Show { slug: String },
    /// Change a study's settings.
    Set {
        slug: String,
        #[arg(long)]
        title: Option<String>,
        /// A file with the consent text shown before the study.
        #[arg(long)]
        consent_file: Option<PathBuf>,
        /// The code the done page shows (e.g. Prolific's completion code).
        #[arg(long)]
        completion_code: Option<String>,
        /// Send finished participants here instead of showing the code ("" removes it).
        #[arg(long)]
        redirect_url: Option<String>,
        /// A started participant holds their cell for this long after last being seen.
        #[arg(long)]
        active_timeout_s: Option<i64>,
        /// Require Prolific's PROLIFIC_PID, SESSION_ID and this STUDY_ID in the link; a
        /// Prolific id then resumes only in its own session ("" stops requiring them).
        #[arg(long)]
        prolific_study_id: Option<String>,
        /// How participants reach the researcher (name, e-mail, ethics committee), shown
        /// with the consent text ("" removes it).
        #[arg(long)]
        contact: Option<String>,
        /// The smallest screen the study may be taken on, `WIDTHxHEIGHT` in CSS pixels
        /// (either orientation; smaller screens are told so before consent).
        #[arg(long, value_parser = parse_screen)]
        min_screen: Option<[i64; 2]>,
        /// Part of the minimum screen: the smallest width in CSS pixels a stimulus may be
        /// shown at (default 300). A window or a rotation that leaves less asks the
        /// participant to turn the phone or enlarge the window, at any point.
        #[arg(long, value_name = "PX")]
        min_stimulus: Option<i64>,
        /// Joins one client address may make per 15 minutes (default 30; raise it for a
        /// lab whose computers share one NAT address).
        #[arg(long, value_name = "N")]
        joins_per_address: Option<i64>,
        /// The most participants the study takes (0 removes the cap); beyond it a join
        /// is told the study is full.
        #[arg(long, value_name = "N")]
        max_participants: Option<i64>,
        /// Let a panel id alone (the link's `pid`) resume its participation in any
        /// browser. Risky: whoever knows or guesses an id takes over that participation.
        /// Off (the default), participants continue elsewhere with their resume code.
        #[arg(long, value_name = "BOOL")]
        resume_by_panel_id: Option<bool>,
        /// The study's exclusion rules (JSON text or a file; "{}" removes them), as the
        /// dashboard's data-quality page previews and applies them.
        #[arg(long, value_name = "JSON|FILE")]
        exclusion_rules: Option<String>,
        /// Ask for fullscreen at the start of each part (leaving it is recorded).
        #[arg(long)]
        fullscreen: Option<bool>,
        /// Erase every participant's identifiers (panel ids, user agents) this many days
        /// after the study closes; `none` (the default) keeps them until erased by hand.
        #[arg(long, value_name = "DAYS|none", value_parser = parse_retention)]
        retention_days: Option<Option<i64>>,
    },
    /// Erase one participant: their trials, device records, problem reports and
    /// identifiers, in one transaction, leaving a tombstone (number, cell, when, by
    /// whom, why). Without --yes it lists what would go and exits non-zero.
    Erase {
        slug: String,
        #[command(flatten)]
        who: WhoArgs,
        /// participant-request, withdrawn, ethics or other.
        #[arg(long)]
        reason: String,
        /// Erase (otherwise only list what would go).
        #[arg(long)]
        yes: bool,
    },
    /// One participant's rows (GDPR art. 15, access): participants.csv's row, their
    /// trials and their device records, as three CSV files in --out.
    CopyOf {
        slug: String,
        #[command(flatten)]
        who: WhoArgs,
        /// The directory to write participant.csv, trials.csv and device-records.csv to.
        #[arg(long)]
        out: PathBuf,
    },
    /// Render every stimulus of the study (every cell's plan) into the cache, with
    /// progress, so that participants never wait for a render.
    Prerender(PrerenderArgs),
    /// Open a study to participants.
    Open {
        /// First render every stimulus into the cache (as `prerender`), with progress.
        #[arg(long)]
        prerender: bool,
        #[command(flatten)]
        stimuli: PrerenderArgs,
    },
    /// Close a study (its link answers "not available").
    Close { slug: String },
}

/// Which participant: exactly one of their number, their panel id or their
/// withdrawal code.
#[derive(Args)]
#[group(required = true, multiple = false)]
pub struct WhoArgs {
    /// The participant's number (the exports' `participant`).
    #[arg(long)]
    participant: Option<i64>,
    /// The panel's participant id (Prolific's PID).
    #[arg(long)]
    external_id: Option<String>,
    /// The withdrawal code the participant was shown (W-ABCD-EFGH).
    #[arg(long)]
    code: Option<String>,
}

impl WhoArgs {
    fn selector(&self) -> Selector {
        match (&self.participant, &self.external_id, &self.code) {
            (Some(n), _, _) => Selector::Participant(*n),
            (_, Some(x), _) => Selector::ExternalId(x.clone()),
            (_, _, Some(c)) => Selector::WithdrawalCode(c.clone()),
            // clap's group requires one.
            (None, None, None) => Selector::Participant(0),
        }
    }
}

fn parse_retention(s: &str) -> std::result::Result<Option<i64>, String> {
    if s.eq_ignore_ascii_case("none") {
        return Ok(None);
    }
    s.parse::<i64>()
        .ok()
        .filter(|d| *d >= 0)
        .map(Some)
        .ok_or_else(|| format!("retention is a number of days (0 or more) or none, not {s:?}"))
}

#[derive(Args)]
pub struct PrerenderArgs {
    slug: String,
    #[command(flatten)]
    stimuli: crate::serve::StimulusArgs,
    /// Queue the stimuli as render jobs for every `diaphane worker` to take (Postgres),
    /// and wait for them, instead of rendering them in this process.
    #[arg(long)]
    through_jobs: bool,
    #[arg(long)]
    reference: bool,
}

pub fn run(what: StudyCommand, database: &str) -> Result<()> {
    if let StudyCommand::Audit {
        package,
        model_root,
        json,
    } = &what
    {
        // Reads no database.
        return audit(package, model_root, *json);
    }
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(async {
        let store = Store::open(database).await?;
        let result = on_store(what, &store, database).await;
        store.close().await;
        result
    })
}

async fn on_store(what: StudyCommand, store: &Store, database: &str) -> Result<()> {
    match what {
        StudyCommand::Import {
            package,
            model_root,
            skip_existing,
        } => {
            let p = read_package(&package)?;
            if skip_existing {
                match store.holds(&p).await? {
                    Holds::Same => {
                        println!("study {:?} is already imported", p.slug);
                        return Ok(());
                    }
                    Holds::Different => bail!(
                        "the study {:?} exists with a different package; export it or choose another slug",
                        p.slug
                    ),
                    Holds::Absent => {}
                }
            }
            verify_against_models(&p, &ModelRoot::new(&model_root))?;
            store.import(&p).await?;
            println!(
                "imported study {:?} ({} scenes, {} text trials) into {database}",
                p.slug,
                p.scenes.len(),
                p.text_trials.iter().filter(|t| !t.practice).count(),
            );
        }
        StudyCommand::Audit {
            package,
            model_root,
            json,
        } => audit(&package, &model_root, json)?,
        StudyCommand::Export { slug, output } => {
            let path = output.write(&mut store.export(&slug).await?)?;
            println!("exported study {slug:?} to {}", path.display());
        }
        StudyCommand::Show { slug } => show(store, &slug).await?,
        StudyCommand::Set {
            slug,
            title,
            consent_file,
            completion_code,
            redirect_url,
            active_timeout_s,
            prolific_study_id,
            contact,
            min_screen,
            min_stimulus,
            joins_per_address,
            max_participants,
            resume_by_panel_id,
            exclusion_rules: rules,
            fullscreen,
            retention_days,
        } => {
            let consent_text = match consent_file {
                Some(f) => Some(std::fs::read_to_string(&f).with_context(|| format!("reading {}", f.display()))?),
                None => None,
            };
            let settings = StudySettings {
                title,
                consent_text,
                completion_code,
                redirect_url: redirect_url.map(|u| (!u.is_empty()).then_some(u)),
                active_timeout_s,
                prolific_study_id: prolific_study_id.map(|id| (!id.is_empty()).then_some(id)),
                contact_text: contact,
                min_screen,
                min_stimulus_px: min_stimulus,
                joins_per_address,
                max_participants: max_participants.map(|n| (n != 0).then_some(n)),
                resume_by_panel_id,
                exclusion_rules: rules.as_deref().map(exclusion_rules).transpose()?,
                fullscreen,
                retention_days,
            };
            store.update_settings(&slug, &settings).await?;
            println!("study {slug:?} updated");
        }
        StudyCommand::Prerender(p) => prerender_study(store, p).await?,
        StudyCommand::Open { prerender, stimuli } => {
            let slug = stimuli.slug.clone();
            if prerender {
                prerender_study(store, stimuli).await?;
            }
            store.set_status(&slug, StudyStatus::Open).await?;
            println!("study {slug:?} is open");
        }
        StudyCommand::Close { slug } => {
            store.set_status(&slug, StudyStatus::Closed).await?;
            println!("study {slug:?} is closed");
        }
        StudyCommand::Erase { slug, who, reason, yes } => {
            let reason = ErasureReason::parse(&reason)?;
            let study = store.study(&slug).await?;
            let selector = who.selector();
            if !yes {
                let plan = store.erasure_plan(study.id, &selector).await?;
                println!("erasing would delete, from study {slug:?}:");
                for line in plan.lines() {
                    println!("  {line}");
                }
                bail!("nothing was erased: run it again with --yes to erase");
            }
            let plan = store.erase(study.id, &selector, reason, "command line").await?;
            println!(
                "erased participant {} of study {slug:?} ({}):",
                plan.participant,
                reason.as_str()
            );
            for line in plan.lines() {
                println!("  {line}");
            }
        }
        StudyCommand::CopyOf { slug, who, out } => {
            let study = store.study(&slug).await?;
            let id = store.select_participant(study.id, &who.selector()).await?;
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            let opts = ExportOptions {
                include_pilots: true,
                deidentify: false,
                participant: Some(id),
            };
            let written = [
                (
                    "participant.csv",
                    export_to(store, &slug, Table::Participants, &out.join("participant.csv"), opts).await?,
                ),
                (
                    "trials.csv",
                    export_to(store, &slug, Table::Trials, &out.join("trials.csv"), opts).await?,
                ),
                ("device-records.csv", {
                    let mut f = diaphane_renderer::files::AtomicFile::create(&out.join("device-records.csv"))?;
                    let n = store.export_device_records(id, &mut f).await?;
                    f.commit()?;
                    n
                }),
            ];
            println!("participant {id} of study {slug:?} → {}:", out.display());
            for (file, n) in written {
                println!("  {file}: {n} rows");
            }
        }
        StudyCommand::List => {
            for s in store.list().await? {
                println!(
                    "{}\t{}\t{} scenes\t{}\t{}",
                    s.slug, s.status, s.scenes, s.created_at, s.title
                );
            }
        }
    }
    Ok(())
}

/// Renders every stimulus of every cell's plan that is not cached yet, printing progress.
async fn prerender_study(store: &Store, a: PrerenderArgs) -> Result<()> {
    let start = std::time::Instant::now();
    let models = Arc::new(ModelRoot::new(&a.stimuli.model_root));
    let stimuli = a.stimuli.open(store)?;
    if a.through_jobs {
        let total = diaphane_server::worker::remote::prerender_through_jobs(
            store,
            &a.slug,
            models,
            &stimuli,
            |(done, failed, total)| {
                println!(
                    "{done}/{total} stimuli in {}{}",
                    stimuli.describe(),
                    if failed > 0 {
                        format!(", {failed} failed")
                    } else {
                        String::new()
                    }
                )
            },
        )
        .await?;
        println!(
            "{total} stimuli of {:?} ready in {:.1} s (through the render jobs)",
            a.slug,
            start.elapsed().as_secs_f64()
        );
        return Ok(());
    }
    let total = prerender(
        store,
        &a.slug,
        models,
        a.stimuli.cache,
        Some(stimuli),
        engine_choice(a.reference),
        |p| match p {
            Progress::Strategy { spec, choice: c } => println!(
                "layer strategy for {} at {}×{}, budget {}: {} (fragment lists {}, depth peeling {:.0} ms)",
                spec.model,
                c.key.width,
                c.key.height,
                c.key.budget,
                diaphane_renderer::export::strategy_name(c.strategy).trim_start_matches("gpu-"),
                c.lists_ms.map_or("do not fit".into(), |l| format!("{l:.0} ms")),
                c.peeling_ms
            ),
            Progress::Stimulus(p) => println!(
                "[{}/{}] {} {}{}",
                p.index + 1,
                p.total,
                p.spec.model,
                p.spec.method.map(|m| m.name()).unwrap_or("-"),
                p.render_ms
                    .map(|ms| format!(" {ms:.0} ms"))
                    .unwrap_or_else(|| " (cached)".into())
            ),
        },
    )
    .await?;
    println!(
        "{total} stimuli of {:?} ready in {:.1} s",
        a.slug,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `study show`: the design, the parts, the cells' fill and the settings.
async fn show(store: &Store, slug: &str) -> Result<()> {
    let study = store.study(slug).await?;
    let p = &study.package;
    let models = plan::test_models(p);
    let rows = plan::latin_rows(p)?;
    println!("{} ({}): {}", study.slug, study.status, study.title);
    println!("models (counterbalanced): {}", models.join(", "));
    let methods: Vec<&str> = p.methods.iter().map(|m| m.name()).collect();
    println!("methods (between subjects): {}", methods.join(", "));
    println!(
        "Latin square ({} rows × {} methods = {} cells):",
        rows.len(),
        methods.len(),
        rows.len() * methods.len()
    );
    for (i, r) in rows.iter().enumerate() {
        let names: Vec<&str> = r.iter().map(|&k| models[k].as_str()).collect();
        println!("  row {}: {}", i + 1, names.join(" → "));
    }
    let trials = plan::plan(p, 0, 0)?;
    println!("parts (trials per participant, practice in brackets):");
    println!("  participant: 1 (consent, age, gender)");
    for part in diaphane_study::Part::ALL {
        let n = trials
            .iter()
            .filter(|t| t.part == part && !t.practice && !t.attention_check)
            .count();
        let k = trials.iter().filter(|t| t.part == part && t.practice).count();
        let c = trials.iter().filter(|t| t.part == part && t.attention_check).count();
        let checks = if c > 0 {
            format!(" + {c} attention check(s)")
        } else {
            String::new()
        };
        println!("  {part}: {n} [{k}]{checks}");
    }
    println!("cell fill (rows × methods, finished + active):");
    for (i, r) in store.cell_counts(slug, unix_now()).await?.iter().enumerate() {
        println!("  row {}: {:?}", i + 1, r);
    }
    println!(
        "completion code: {}; redirect: {}",
        study.completion_code,
        study.redirect_url.as_deref().unwrap_or("none")
    );
    Ok(())
}

/// `study audit`: every label's look in every method, and a summary.
fn audit(package: &Path, model_root: &Path, json: bool) -> Result<()> {
    let p = read_package(package)?;
    let models = ModelRoot::new(model_root);
    let rows = diaphane_generator::audit_package(&p, |file| Ok(models.load(file)?))?;
    let failing = rows.iter().filter(|r| r.problem.is_some()).count();
    if json {
        println!("{}", serde_json::to_string_pretty(&rows)?);
    } else {
        // Each method's demands, derived from its definition, once before the rows.
        let mut derivations: Vec<(&str, &str)> = Vec::new();
        for r in &rows {
            if !derivations.iter().any(|(m, _)| *m == r.method) {
                derivations.push((&r.method, r.why));
            }
        }
        println!("what each method demands of its labels:");
        for (m, why) in &derivations {
            println!("  {m}: {why}");
        }
        println!();
        println!(
            "{:<28} {:<6} {:<12} {:<20} {:>6} {:>8}  {:<22} problem",
            "scene", "task", "label", "method", "seen", "contrast", "demand"
        );
        for r in &rows {
            println!(
                "{:<28} {:<6} {:<12} {:<20} {:>5.0}% {:>8.2}  {:<22} {}",
                r.scene,
                format!("{:?}", r.task).to_lowercase(),
                r.label,
                r.method,
                r.seen * 100.0,
                r.contrast,
                r.demand,
                r.problem.as_deref().unwrap_or("")
            );
        }
        println!("{failing} of {} label looks fail their demand", rows.len());
    }
    if failing > 0 {
        bail!(
            "{failing} of {} label looks fail what their method demands of them",
            rows.len()
        );
    }
    Ok(())
}

/// `WIDTHxHEIGHT` (or `WIDTH×HEIGHT`) in pixels.
fn parse_screen(s: &str) -> Result<[i64; 2], String> {
    let (w, h) = s
        .split_once(['x', 'X', '×'])
        .ok_or_else(|| format!("a screen size is WIDTHxHEIGHT, e.g. 1024x700, not {s:?}"))?;
    let px = |v: &str| {
        v.trim()
            .parse::<i64>()
            .map_err(|_| format!("{v:?} is not a whole number of pixels"))
    };
    Ok([px(w)?, px(h)?])
}

#[cfg(test)]
mod tests {
    use super::parse_screen;

    #[test]
    fn screen_sizes_parse_and_refuse_clearly() {
        assert_eq!(parse_screen("1024x700"), Ok([1024, 700]));
        assert_eq!(parse_screen("360×640"), Ok([360, 640]));
        assert_eq!(parse_screen(" 0 X 0 "), Ok([0, 0]));
        assert!(parse_screen("1024").unwrap_err().contains("WIDTHxHEIGHT"));
        assert!(parse_screen("wide x 700").unwrap_err().contains("\"wide \""));
    }
}
