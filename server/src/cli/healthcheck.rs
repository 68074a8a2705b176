//! `orchard healthcheck`: asks the service on this machine for `/healthz`
//! and exits 0 on a 200, 1 otherwise. It is the Docker image's
//! `HEALTHCHECK`, so the image needs no HTTP client.

use std::io::{BufRead as _, BufReader, Write as _};
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr, SocketAddr, TcpStream};
use std::time::Duration;

use anyhow::Context as _;
use orchard_server::service::config::DEFAULT_BIND;

/// Arguments of `orchard healthcheck`.
#[derive(Debug, clap::Args)]
pub(crate) struct HealthcheckArgs {
    /// The service's listen address; an unspecified one (0.0.0.0, [::]) is asked on loopback.
    #[arg(long, env = "ORCHARD_BIND", default_value = DEFAULT_BIND)]
    bind: SocketAddr,
    /// The path to ask for.
    #[arg(long, default_value = "/healthz")]
    path: String,
    /// Seconds to wait for the connection and for the answer.
    #[arg(long, default_value_t = 3)]
    timeout_secs: u64,
}

/// Sends one `GET` and checks the status line.
pub(crate) fn run(args: &HealthcheckArgs) -> anyhow::Result<()> {
    let mut addr = args.bind;
    if addr.ip().is_unspecified() {
        addr.set_ip(match addr.ip() {
            IpAddr::V4(_) => IpAddr::V4(Ipv4Addr::LOCALHOST),
            IpAddr::V6(_) => IpAddr::V6(Ipv6Addr::LOCALHOST),
        });
    }
    let timeout = Duration::from_secs(args.timeout_secs.max(1));
    let mut stream = TcpStream::connect_timeout(&addr, timeout).with_context(|| format!("connecting to {addr}"))?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))?;
    write!(stream, "GET {} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n", args.path)
        .with_context(|| format!("asking {addr}"))?;
    let mut status_line = String::new();
    BufReader::new(stream).read_line(&mut status_line).with_context(|| format!("reading the answer of {addr}"))?;
    let status_line = status_line.trim_end();
    if status_line.split_whitespace().nth(1) == Some("200") {
        println!("http://{addr}{}: {status_line}", args.path);
        Ok(())
    } else {
        anyhow::bail!("http://{addr}{} answered {status_line:?}", args.path)
    }
}
