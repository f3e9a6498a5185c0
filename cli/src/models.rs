//! `models build`, `models list`.

use std::path::{Path, PathBuf};

use anyhow::{Result, bail};
use clap::Subcommand;
use diaphane_renderer::modelgen::{Built, Catalogue};

#[derive(Subcommand)]
pub enum ModelsCommand {
    /// Generate the catalogue's generated models that are missing (or all with --all).
    Build {
        #[arg(long, default_value = "models/catalogue.json")]
        catalogue: PathBuf,
        /// Regenerate every model with a recipe, committed ones included.
        #[arg(long)]
        all: bool,
        /// Regenerate and compare with the files on disk instead of writing.
        #[arg(long)]
        check: bool,
    },
    /// Print the catalogue with triangle counts as loaded.
    List {
        #[arg(long, default_value = "models/catalogue.json")]
        catalogue: PathBuf,
    },
}

pub fn run(what: ModelsCommand) -> Result<()> {
    match what {
        ModelsCommand::Build { catalogue, all, check } => build(&catalogue, all, check),
        ModelsCommand::List { catalogue } => list(&catalogue),
    }
}

fn build(catalogue: &Path, all: bool, check: bool) -> Result<()> {
    let dir = catalogue.parent().unwrap_or(Path::new("."));
    let mut differ = Vec::new();
    for (path, built) in Catalogue::load(catalogue)?.build(dir, all, check)? {
        match built {
            Built::Generated(bytes) => println!("{}: generated ({bytes} bytes)", path.display()),
            Built::Identical => println!("{}: identical", path.display()),
            Built::Differs => {
                println!("{}: DIFFERS", path.display());
                differ.push(path.display().to_string());
            }
            Built::NotGenerated => println!("{}: not generated yet (run `diaphane models build`)", path.display()),
        }
    }
    if !differ.is_empty() {
        bail!("regenerated models differ from the files: {}", differ.join(", "));
    }
    Ok(())
}

fn list(catalogue: &Path) -> Result<()> {
    let cat = Catalogue::load(catalogue)?;
    let dir = catalogue.parent().unwrap_or(Path::new("."));
    for m in &cat.models {
        let path = m.path(dir);
        let status = match diaphane_renderer::geometry::load_obj(&path) {
            Ok(model) => format!("{} triangles, {} meshes", model.triangle_count(), model.meshes.len()),
            Err(e) => format!("not loadable: {e}"),
        };
        println!("{}\t{}\t{}", m.name, path.display(), status);
    }
    Ok(())
}
