//! `models build`, `models list`, and `models add` (a model of one's own, as the
//! dashboard's upload stores it).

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
    /// Add an OBJ file as an uploaded model, checked and stored as the dashboard's
    /// upload is (content-addressed under the model root's models/uploads/); recipes
    /// then name it "upload:NAME".
    Add {
        file: PathBuf,
        /// The model's name (a–z, 0–9, - and _); default: from the file's name.
        #[arg(long)]
        name: Option<String>,
        /// The account it belongs to (an experimenter's e-mail); default: the first
        /// administrator.
        #[arg(long)]
        owner: Option<String>,
        /// Replace the owner's model of the same name (not while a study uses it).
        #[arg(long)]
        replace: bool,
        /// The server's model root (its --model-root).
        #[arg(long, default_value = ".")]
        model_root: PathBuf,
    },
}

pub fn run(what: ModelsCommand, database: &str) -> Result<()> {
    match what {
        ModelsCommand::Build { catalogue, all, check } => build(&catalogue, all, check),
        ModelsCommand::List { catalogue } => list(&catalogue),
        ModelsCommand::Add {
            file,
            name,
            owner,
            replace,
            model_root,
        } => add(&file, name, owner, replace, &model_root, database),
    }
}

fn add(
    file: &Path,
    name: Option<String>,
    owner: Option<String>,
    replace: bool,
    root: &Path,
    database: &str,
) -> Result<()> {
    use diaphane_server::models::MAX_MODEL_BYTES;
    let size = std::fs::metadata(file)
        .map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?
        .len();
    if size > MAX_MODEL_BYTES {
        bail!(
            "{}: {size} bytes; a model may have at most {} MiB",
            file.display(),
            MAX_MODEL_BYTES >> 20
        );
    }
    let bytes = std::fs::read(file).map_err(|e| anyhow::anyhow!("{}: {e}", file.display()))?;
    let name = name.unwrap_or_else(|| diaphane_server::models::name_from_file(&file.display().to_string()));
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = diaphane_server::store::Store::open(database).await?;
        let result = async {
            let owner = match &owner {
                Some(email) => Some(
                    store
                        .experimenter_by_email(email)
                        .await?
                        .ok_or_else(|| anyhow::anyhow!("no account {email:?} (diaphane admin add …)"))?
                        .id,
                ),
                None => store.first_admin().await?,
            };
            let (id, inspected) =
                diaphane_server::models::add_model(&store, root, owner, &name, bytes, replace).await?;
            println!(
                "added model {name:?} (id {id}): {} vertices, {} triangles, {} meshes; file {}; recipes name it \"upload:{name}\"",
                inspected.vertices,
                inspected.triangles,
                inspected.meshes,
                diaphane_server::store::upload_file(&inspected.blake3)
            );
            for line in inspected.ignored_lines() {
                println!("  {line}");
            }
            anyhow::Ok(())
        }
        .await;
        store.close().await;
        result
    })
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
