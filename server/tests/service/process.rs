//! The `orchard serve` binary as a separate process: for tests that kill it,
//! restart it on the same data folder, or read its memory from `/proc`
//! (an in-process server would share the test harness's memory).

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A running `orchard serve` child; killed when dropped.
pub(crate) struct ServerProcess {
    pub(crate) child: Child,
    /// `http://127.0.0.1:PORT`.
    pub(crate) base: String,
    pub(crate) port: u16,
    data_dir: PathBuf,
    args: Vec<String>,
}

/// A free loopback port (bound and released; the server binds it next).
pub(crate) fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").and_then(|l| l.local_addr()).map(|a| a.port()).expect("free port")
}

impl ServerProcess {
    /// Starts `orchard serve` on `port` with one worker and the data in
    /// `data_dir`, plus `args`, and waits (up to 30 s) until it answers.
    pub(crate) async fn start(data_dir: &Path, port: u16, args: &[&str]) -> Self {
        let mut me = Self {
            child: spawn(data_dir, port, args),
            base: format!("http://127.0.0.1:{port}"),
            port,
            data_dir: data_dir.to_owned(),
            args: args.iter().map(|s| (*s).to_owned()).collect(),
        };
        me.wait_healthy().await;
        me
    }

    /// `base` + `path`.
    pub(crate) fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    async fn wait_healthy(&mut self) {
        let client = reqwest::Client::builder().timeout(Duration::from_secs(2)).build().expect("client");
        let t = Instant::now();
        loop {
            if client.get(self.url("/healthz")).send().await.is_ok_and(|r| r.status().is_success()) {
                return;
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                panic!("orchard serve exited before answering: {status}");
            }
            assert!(t.elapsed() < Duration::from_secs(30), "orchard serve did not come up on {}", self.base);
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    /// Kills the process (SIGKILL, as `kill -9`) and reaps it.
    pub(crate) fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Kills the process and starts it again with the same folder, port and flags.
    pub(crate) async fn restart(&mut self) {
        self.kill();
        let args: Vec<&str> = self.args.iter().map(String::as_str).collect();
        self.child = spawn(&self.data_dir, self.port, &args);
        self.wait_healthy().await;
    }

    /// A field of `/proc/PID/status` in KiB (`VmHWM` is the peak resident
    /// set, `VmRSS` the current one); `None` once the process is gone.
    pub(crate) fn status_kib(&self, field: &str) -> Option<u64> {
        let text = std::fs::read_to_string(format!("/proc/{}/status", self.child.id())).ok()?;
        let line = text.lines().find(|l| l.starts_with(field) && l[field.len()..].starts_with(':'))?;
        line[field.len() + 1..].trim().trim_end_matches("kB").trim().parse().ok()
    }

    /// Peak resident memory so far, MiB.
    pub(crate) fn peak_rss_mib(&self) -> f64 {
        self.status_kib("VmHWM").map_or(f64::NAN, |k| k as f64 / 1024.0)
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        self.kill();
    }
}

fn spawn(data_dir: &Path, port: u16, args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_orchard"))
        .args(["serve", "--bind", &format!("127.0.0.1:{port}"), "--workers", "1", "--rate-limit", "0"])
        .arg("--data-dir")
        .arg(data_dir)
        .args(args)
        .env("RUST_LOG", "warn")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("orchard serve starts")
}
