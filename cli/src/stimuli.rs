//! `stimuli gc`.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use clap::Subcommand;
use diaphane_renderer::ModelRoot;
use diaphane_server::store::Store;
use diaphane_server::worker::gc;

#[derive(Subcommand)]
pub enum StimuliCommand {
    /// Find the stored stimuli that no study of the database refers to (deleted drafts,
    /// regenerated packages) and report them; with --delete, delete them. Every study's
    /// every cell is planned, whatever its status.
    Gc {
        /// The store (as `serve --stimulus-store`; default: file:// of --cache).
        #[arg(long, env = "DIAPHANE_STIMULUS_STORE")]
        stimulus_store: Option<String>,
        #[arg(long, default_value = "data/stimuli")]
        cache: PathBuf,
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
        /// Delete what the report lists (without it, nothing is deleted).
        #[arg(long)]
        delete: bool,
        /// List every hash the report counts.
        #[arg(long)]
        verbose: bool,
    },
}

pub fn run(what: StimuliCommand, database: &str) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = Store::open(database).await?;
        let result = match what {
            StimuliCommand::Gc {
                stimulus_store,
                cache,
                model_root,
                delete,
                verbose,
            } => {
                let stimuli = crate::serve::open_stimulus_store(stimulus_store.as_deref(), &cache, &store)?;
                let models = Arc::new(ModelRoot::new(&model_root));
                gc_store(&store, &stimuli, models, delete, verbose).await
            }
        };
        store.close().await;
        result
    })
}

async fn gc_store(
    store: &Store,
    stimuli: &diaphane_server::worker::StimulusStore,
    models: Arc<ModelRoot>,
    delete: bool,
    verbose: bool,
) -> Result<()> {
    let c = gc::survey(store, stimuli, models).await?;
    let mib = |b: u64| b as f64 / (1u64 << 20) as f64;
    println!(
        "{}: {} stimuli ({:.1} MiB) referred to by the {} studies' plans; {} ({:.1} MiB) referred to by none",
        stimuli.describe(),
        c.kept,
        mib(c.kept_bytes),
        c.studies,
        c.unreferenced.len(),
        mib(c.unreferenced_bytes())
    );
    if verbose {
        for s in &c.unreferenced {
            println!("  {} {} bytes", s.hash, s.bytes);
        }
    }
    if delete {
        let n = gc::collect(stimuli, &c).await?;
        println!("deleted {n} stimuli ({:.1} MiB)", mib(c.unreferenced_bytes()));
    } else if !c.unreferenced.is_empty() {
        println!("nothing deleted: run again with --delete to delete them");
    }
    Ok(())
}
