//! `diaphane export`: a study's tables as files fit to share.

use super::*;

#[derive(Subcommand)]
pub enum ExportCommand {
    /// trials.csv: one row per trial (`diaphane export codebook` describes the columns).
    Trials {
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
    },
    /// participants.csv: one row per participant.
    Participants {
        #[arg(long)]
        study: String,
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
    },
    /// codebook.csv: every column of both files with its type, unit and meaning.
    Codebook {
        /// The file to write (`-`: standard output).
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn export(what: ExportCommand, database: &str) -> Result<()> {
    let opts = |include_pilots: bool, deidentify: bool| ExportOptions {
        include_pilots,
        deidentify,
        participant: None,
    };
    let (study, out, table, opts) = match &what {
        ExportCommand::Trials {
            study,
            out,
            include_pilots,
            deidentify,
        } => (study, out, Table::Trials, opts(*include_pilots, *deidentify)),
        ExportCommand::Participants {
            study,
            out,
            include_pilots,
            deidentify,
        } => (study, out, Table::Participants, opts(*include_pilots, *deidentify)),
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
