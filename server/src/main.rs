//! The `orchard` command: the map service and the tools around it.
//!
//! `main` only parses the command line, sets up logging and hands over to
//! [`cli`]; every subcommand lives in its own module there.

mod cli;

use clap::Parser;
use orchard_server::service::config::LogFormat;

fn main() -> std::process::ExitCode {
    let args = cli::Cli::parse();
    init_logging(args.log_format);
    match cli::run(args) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", describe(&err));
            std::process::ExitCode::FAILURE
        }
    }
}

/// Logs to stderr as text (coloured on a terminal) or JSON lines; `RUST_LOG`
/// overrides the `info` filter.
fn init_logging(format: LogFormat) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let logs = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi);
    match format {
        LogFormat::Text => logs.init(),
        LogFormat::Json => logs.json().flatten_event(true).with_current_span(true).with_span_list(true).init(),
    }
}

/// The error and its causes on one line, skipping causes whose text the
/// message before already includes (core errors embed their cause).
fn describe(err: &anyhow::Error) -> String {
    let mut text = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !text.contains(&c) {
            text = format!("{text}: {c}");
        }
    }
    text
}
