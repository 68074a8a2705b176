//! The `orchard` command: the map service and the tools around it.
//!
//! `main` only parses the command line, sets up logging and hands over to
//! [`cli`]; every subcommand lives in its own module there.

mod cli;

use clap::Parser;
use orchard_server::service::config::LogFormat;

fn main() -> std::process::ExitCode {
    quiet_broken_pipe();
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

/// Ends the process quietly when stdout's reader has gone (`orchard eval
/// detect | head`): `println!` panics on a broken pipe, as Rust ignores
/// SIGPIPE, and the crate forbids the `unsafe` that would restore it. The
/// exit status is the shell's for a process killed by SIGPIPE (128 + 13).
fn quiet_broken_pipe() {
    let default = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        let text = info.payload().downcast_ref::<String>().map(String::as_str).or_else(|| info.payload().downcast_ref::<&str>().copied()).unwrap_or("");
        if text.starts_with("failed printing to stdout") && text.contains("Broken pipe") {
            std::process::exit(141);
        }
        default(info);
    }));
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
