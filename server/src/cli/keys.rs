//! `orchard keys create --role ROLE`: creates an API key for the service and
//! prints it once; only its hash is stored.

use std::path::PathBuf;

use orchard_server::service::auth::{create_key, Role};
use orchard_server::service::config::DEFAULT_DATA_DIR;

/// `orchard keys` subcommands.
#[derive(Debug, clap::Subcommand)]
pub(crate) enum KeysCommand {
    /// Create a key and print it (it cannot be shown again).
    Create(CreateArgs),
}

/// Arguments of `orchard keys create`.
#[derive(Debug, clap::Args)]
pub(crate) struct CreateArgs {
    /// What the key may do: manager (upload, delete, re-process), robot or dashboard (read, routes).
    #[arg(long, value_enum)]
    role: Role,
    /// A note to tell keys apart.
    #[arg(long, default_value = "")]
    label: String,
    /// The service's data folder.
    #[arg(long, env = "ORCHARD_DATA_DIR", default_value = DEFAULT_DATA_DIR)]
    data_dir: PathBuf,
    /// The service's database. Default: `orchard.db` in the data folder.
    #[arg(long, env = "ORCHARD_DATABASE")]
    database: Option<PathBuf>,
}

/// Runs a `keys` subcommand.
pub(crate) fn run(cmd: KeysCommand) -> anyhow::Result<()> {
    let KeysCommand::Create(args) = cmd;
    let runtime = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    runtime.block_on(async {
        std::fs::create_dir_all(&args.data_dir)?;
        let path = args.database.unwrap_or_else(|| args.data_dir.join("orchard.db"));
        let db = orchard_server::service::db::connect(&path).await?;
        let key = create_key(&db, args.role, &args.label).await?;
        db.close().await;
        eprintln!("created a {} key; store it now, it cannot be shown again:", args.role.name());
        println!("{key}");
        Ok(())
    })
}
