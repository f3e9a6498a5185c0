//! `diaphane export`: a study's tables as files fit to share.

use super::*;

/// What `export trials` and `export participants` take.
#[derive(Args)]
pub struct TableArgs {
    #[arg(long)]
    study: String,
    /// The file to write (`-`: standard output).
    #[arg(long)]
    out: PathBuf,
    /// Include pilot runs, with a `pilot` column (left out by default).
    #[arg(long)]
    include_pilots: bool,
    /// The version fit to share (OSF, Zenodo): panel ids dropped, user agents as
    /// browser and OS families, clock times as seconds since consent, the
    /// experimenter's free-text reasons replaced (the codebook says each rule).
    #[arg(long)]
    deidentify: bool,
}

#[derive(Subcommand)]
pub enum ExportCommand {
    /// trials.csv: one row per trial (`diaphane export codebook` describes the columns).
    Trials(TableArgs),
    /// participants.csv: one row per participant.
    Participants(TableArgs),
    /// codebook.csv: every column of both files with its type, unit and meaning.
    Codebook {
        /// The file to write (`-`: standard output).
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn export(what: ExportCommand, database: &str) -> Result<()> {
    let (a, table) = match &what {
        ExportCommand::Trials(a) => (a, Table::Trials),
        ExportCommand::Participants(a) => (a, Table::Participants),
        ExportCommand::Codebook { out } => {
            let bytes = diaphane_server::export::codebook_csv();
            if out.as_os_str() == "-" {
                std::io::Write::write_all(&mut std::io::stdout(), &bytes)?;
            } else {
                let mut f = diaphane_renderer::files::AtomicFile::create(out)?;
                std::io::Write::write_all(&mut f, &bytes)?;
                f.commit()?;
                eprintln!("codebook → {}", out.display());
            }
            return Ok(());
        }
    };
    let (study, out) = (&a.study, &a.out);
    let opts = ExportOptions {
        include_pilots: a.include_pilots,
        deidentify: a.deidentify,
        participant: None,
    };
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = Store::open(database).await?;
        let n = export_to(&store, study, table, out, opts).await;
        store.close().await;
        let n = n.with_context(|| format!("exporting to {}", out.display()))?;
        if out.as_os_str() == "-" {
            eprintln!("{n} rows");
        } else {
            eprintln!("{n} rows → {}", out.display());
        }
        Ok(())
    })
}
