//! `orchard serve`: the map service. Settings are flags or `ORCHARD_*`
//! environment variables (see `orchard serve --help`).

use orchard_server::service::{shutdown_signal, Application, Config};

/// Arguments of `orchard serve`.
#[derive(Debug, clap::Args)]
pub(crate) struct ServeArgs {
    #[command(flatten)]
    config: Config,
}

/// Runs the service until SIGINT or SIGTERM.
pub(crate) fn run(args: ServeArgs) -> anyhow::Result<()> {
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async {
        let app = Application::build(args.config).await?;
        app.run_until_stopped(shutdown_signal()).await
    })
}
