//! The service's settings: one typed struct, each field a flag and an
//! environment variable, each default written once as a const.

use std::net::SocketAddr;
use std::path::PathBuf;

/// Default listen address: loopback only.
pub const DEFAULT_BIND: &str = "127.0.0.1:8080";
/// Default data folder (database, blobs, results).
pub const DEFAULT_DATA_DIR: &str = "./data";
/// Default upload size limit: 4 GiB.
pub const DEFAULT_MAX_UPLOAD_BYTES: u64 = 4 << 30;
/// Default number of jobs that may wait in the queue before uploads get 503.
pub const DEFAULT_QUEUE_CAPACITY: u32 = 64;
/// Default per-client request rate (requests per second; 0 turns the limit off).
pub const DEFAULT_RATE_LIMIT: u32 = 20_000;
/// Default seconds a shutdown waits for running stages to reach a checkpoint.
pub const DEFAULT_SHUTDOWN_GRACE_SECS: u64 = 20;
/// Uploads up to this size are read whole before the 202; larger ones have
/// their header and first [`SAMPLE_BYTES`] checked. Default: 256 MiB.
pub const DEFAULT_FULL_VALIDATION_BYTES: u64 = 256 << 20;
/// How much of a large upload is read as a sample before answering.
pub const SAMPLE_BYTES: u64 = 16 << 20;
/// Default `Retry-After` for a full queue, seconds.
pub const DEFAULT_RETRY_AFTER_SECS: u64 = 30;

/// Default log format.
pub const DEFAULT_LOG_FORMAT: LogFormat = LogFormat::Text;

/// How log lines are written (`--log-format`, `ORCHARD_LOG_FORMAT`; every subcommand).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line (fields flattened, spans listed), for log collectors.
    Json,
}

/// CPU priority of pipeline work (`--job-priority`, `ORCHARD_JOB_PRIORITY`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum JobPriority {
    /// Below the API's threads (nice 19 on Linux): route queries stay fast
    /// while a map is processed; jobs still get every idle cycle.
    Low,
    /// The same as the API's threads.
    Normal,
}

/// Default CPU priority of pipeline work.
pub const DEFAULT_JOB_PRIORITY: JobPriority = JobPriority::Low;

/// Settings of `orchard serve`.
#[derive(Debug, Clone, clap::Args)]
pub struct Config {
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "ORCHARD_BIND", default_value = DEFAULT_BIND)]
    pub bind: SocketAddr,
    /// Data folder: the SQLite database, uploaded clouds and results.
    #[arg(long, env = "ORCHARD_DATA_DIR", default_value = DEFAULT_DATA_DIR)]
    pub data_dir: PathBuf,
    /// SQLite database file. Default: `orchard.db` in the data folder.
    #[arg(long, env = "ORCHARD_DATABASE")]
    pub database: Option<PathBuf>,
    /// Pipeline workers; 0 means one per core.
    #[arg(long, env = "ORCHARD_WORKERS", default_value_t = 0)]
    pub workers: usize,
    /// Largest accepted upload, bytes.
    #[arg(long, env = "ORCHARD_MAX_UPLOAD_BYTES", default_value_t = DEFAULT_MAX_UPLOAD_BYTES)]
    pub max_upload_bytes: u64,
    /// Jobs that may wait in the queue; beyond that, 503 with Retry-After.
    #[arg(long, env = "ORCHARD_QUEUE_CAPACITY", default_value_t = DEFAULT_QUEUE_CAPACITY)]
    pub queue_capacity: u32,
    /// Requests per second allowed per client (API key or address); 0 disables the limit.
    #[arg(long, env = "ORCHARD_RATE_LIMIT", default_value_t = DEFAULT_RATE_LIMIT)]
    pub rate_limit: u32,
    /// Seconds a shutdown waits for running stages to stop at a checkpoint.
    #[arg(long, env = "ORCHARD_SHUTDOWN_GRACE_SECS", default_value_t = DEFAULT_SHUTDOWN_GRACE_SECS)]
    pub shutdown_grace_secs: u64,
    /// Uploads up to this many bytes are read whole before the answer; larger
    /// ones have their header and a sample checked.
    #[arg(long, env = "ORCHARD_FULL_VALIDATION_BYTES", default_value_t = DEFAULT_FULL_VALIDATION_BYTES)]
    pub full_validation_bytes: u64,
    /// Refuse clouds whose header claims more points than this.
    #[arg(long, env = "ORCHARD_MAX_POINTS", default_value_t = orchard_core::io::DEFAULT_MAX_POINTS)]
    pub max_points: u64,
    /// CPU priority of pipeline work (job threads and the thread pool they use).
    #[arg(long, env = "ORCHARD_JOB_PRIORITY", value_enum, default_value_t = DEFAULT_JOB_PRIORITY)]
    pub job_priority: JobPriority,
}

impl Config {
    /// Settings for a server in `data_dir` on a free loopback port (tests).
    #[must_use]
    pub fn for_tests(data_dir: PathBuf) -> Self {
        Self {
            bind: SocketAddr::from(([127, 0, 0, 1], 0)),
            data_dir,
            database: None,
            workers: 1,
            max_upload_bytes: DEFAULT_MAX_UPLOAD_BYTES,
            queue_capacity: DEFAULT_QUEUE_CAPACITY,
            rate_limit: 0,
            shutdown_grace_secs: 5,
            full_validation_bytes: DEFAULT_FULL_VALIDATION_BYTES,
            max_points: orchard_core::io::DEFAULT_MAX_POINTS,
            // Tests poll jobs beside other tests' work; at the lowest
            // priority a busy machine would starve them (the priority has
            // its own test, `tests/priority.rs`).
            job_priority: JobPriority::Normal,
        }
    }

    /// The database file in use.
    #[must_use]
    pub fn database_path(&self) -> PathBuf {
        self.database.clone().unwrap_or_else(|| self.data_dir.join("orchard.db"))
    }

    /// Worker count with 0 resolved to the number of cores.
    #[must_use]
    pub fn worker_count(&self) -> usize {
        if self.workers > 0 {
            self.workers
        } else {
            std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
        }
    }
}
