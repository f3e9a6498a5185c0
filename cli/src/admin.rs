//! `admin create`, `admin password`, `admin list`.

use anyhow::{Context, Result, bail};
use clap::Subcommand;
use diaphane_server::auth::hash_password;
use diaphane_server::store::Store;

#[derive(Subcommand)]
pub enum AdminCommand {
    /// Create an account (an administrator unless --experimenter), the password read
    /// from standard input (one line) so that it never shows in the process list.
    Create {
        #[arg(long)]
        email: String,
        #[arg(long, required = true)]
        password_stdin: bool,
        /// An experimenter who sees only the studies they have a role on.
        #[arg(long)]
        experimenter: bool,
    },
    /// Set a new password (read from standard input); the account's sessions end.
    Password {
        #[arg(long)]
        email: String,
        #[arg(long, required = true)]
        password_stdin: bool,
    },
    /// List the accounts.
    List,
}

/// One line of standard input, without its line end.
fn read_password() -> Result<String> {
    let mut line = String::new();
    std::io::stdin()
        .read_line(&mut line)
        .context("reading the password from standard input")?;
    let password = line.trim_end_matches(['\r', '\n']).to_string();
    if password.is_empty() {
        bail!("no password on standard input (e.g. `printf '%s\\n' \"$PASSWORD\" | diaphane admin create …`)");
    }
    Ok(password)
}

pub fn run(what: AdminCommand, database: &str) -> Result<()> {
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        let store = Store::open(database).await?;
        match what {
            AdminCommand::Create {
                email, experimenter, ..
            } => {
                let hash = hash_password(&read_password()?)?;
                let who = store.create_experimenter(&email, &hash, !experimenter).await?;
                let role = if who.is_admin { "administrator" } else { "experimenter" };
                println!("created {role} {} (id {})", who.email, who.id);
            }
            AdminCommand::Password { email, .. } => {
                let who = store
                    .experimenter_by_email(&email)
                    .await?
                    .with_context(|| format!("no account for {email:?}"))?;
                store.set_password(who.id, &hash_password(&read_password()?)?).await?;
                println!("password of {} changed; its sessions ended", who.email);
            }
            AdminCommand::List => {
                for e in store.experimenters().await? {
                    let role = if e.is_admin { "administrator" } else { "experimenter" };
                    println!("{}\t{role}", e.email);
                }
            }
        }
        store.close().await;
        Ok(())
    })
}
