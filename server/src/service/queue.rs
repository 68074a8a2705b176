//! The job queue: jobs live in SQLite (`db::jobs`), so they survive a
//! restart; this module holds what is only in memory — the wake-up signal,
//! progress events for server-sent events, cancel flags of running jobs —
//! and the workers.
//!
//! A worker is a tokio task that claims a job, hands the CPU work to a
//! dedicated OS thread (never a runtime thread), relays the thread's
//! progress into the database and to listeners, and commits the result as a
//! new map version in one transaction. Workers follow
//! zero-to-production's `try_execute_task` shape: [`Worker::try_execute`]
//! says whether it found work, the loop decides whether to wait.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use anyhow::Context as _;
use sqlx::SqlitePool;
use tokio::sync::{broadcast, mpsc, oneshot, Notify};

use super::config::{Config, JobPriority};
use super::db;
use super::db::jobs::JobRow;
use super::graphs::GraphCache;
use super::metrics::Metrics;
use super::pipeline::{self, RunError, RunInput};

/// A change to a job, for listeners (server-sent events).
#[derive(Debug, Clone)]
pub struct JobEvent {
    /// The job that changed.
    pub job_id: String,
}

/// In-memory side of the queue, shared by handlers and workers.
#[derive(Debug, Clone)]
pub struct JobQueue {
    inner: Arc<Inner>,
}

#[derive(Debug)]
struct Inner {
    wake: Notify,
    events: broadcast::Sender<JobEvent>,
    cancels: Mutex<HashMap<String, Arc<AtomicBool>>>,
    stopping: Arc<AtomicBool>,
    /// Worker tasks alive (see [`WorkerAlive`]).
    workers: AtomicUsize,
}

impl Default for JobQueue {
    fn default() -> Self {
        Self::new()
    }
}

impl JobQueue {
    /// An empty queue side.
    #[must_use]
    pub fn new() -> Self {
        let (events, _) = broadcast::channel(1024);
        Self {
            inner: Arc::new(Inner {
                wake: Notify::new(),
                events,
                cancels: Mutex::new(HashMap::new()),
                stopping: Arc::new(AtomicBool::new(false)),
                workers: AtomicUsize::new(0),
            }),
        }
    }

    /// Tells idle workers a job was queued.
    pub fn wake(&self) {
        self.inner.wake.notify_waiters();
        self.inner.wake.notify_one();
    }

    /// Announces a change of `job_id`.
    pub fn publish(&self, job_id: &str) {
        let _ = self.inner.events.send(JobEvent { job_id: job_id.to_owned() });
    }

    /// Listens to job changes.
    #[must_use]
    pub fn subscribe(&self) -> broadcast::Receiver<JobEvent> {
        self.inner.events.subscribe()
    }

    /// Asks a running job's thread to stop at its next checkpoint.
    pub fn cancel_running(&self, job_id: &str) {
        if let Some(flag) = self.lock_cancels().get(job_id) {
            flag.store(true, Ordering::SeqCst);
        }
    }

    /// Starts the shutdown: workers take no new job and running ones stop at
    /// their next checkpoint and go back to the queue.
    pub fn stop(&self) {
        self.inner.stopping.store(true, Ordering::SeqCst);
        self.inner.wake.notify_waiters();
    }

    /// Whether [`JobQueue::stop`] was called.
    #[must_use]
    pub fn is_stopping(&self) -> bool {
        self.inner.stopping.load(Ordering::SeqCst)
    }

    /// How many worker tasks are alive.
    #[must_use]
    pub fn running_workers(&self) -> usize {
        self.inner.workers.load(Ordering::SeqCst)
    }

    fn lock_cancels(&self) -> std::sync::MutexGuard<'_, HashMap<String, Arc<AtomicBool>>> {
        self.inner.cancels.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Counts a worker task as alive until dropped (with the task, however it
/// ends, panics included).
#[derive(Debug)]
struct WorkerAlive(JobQueue);

impl WorkerAlive {
    fn new(queue: &JobQueue) -> Self {
        queue.inner.workers.fetch_add(1, Ordering::SeqCst);
        Self(queue.clone())
    }
}

impl Drop for WorkerAlive {
    fn drop(&mut self) {
        self.0.inner.workers.fetch_sub(1, Ordering::SeqCst);
    }
}

/// What one attempt at the queue found.
#[derive(Debug, PartialEq, Eq)]
pub enum ExecutionOutcome {
    /// A job was run (whatever its outcome).
    TaskCompleted,
    /// Nothing was queued.
    EmptyQueue,
}

/// One worker.
#[derive(Debug, Clone)]
pub struct Worker {
    /// Worker number, for logs and thread names.
    pub index: usize,
    /// The store.
    pub db: SqlitePool,
    /// Settings.
    pub config: Arc<Config>,
    /// Queue signals.
    pub queue: JobQueue,
    /// Graph cache to refresh after a commit.
    pub graphs: GraphCache,
    /// Where stage durations are recorded.
    pub metrics: Arc<Metrics>,
}

impl Worker {
    /// Starts [`Worker::run`] on the runtime; the worker counts as running
    /// (readiness, metrics) from this call until its task ends.
    pub fn spawn(self) -> tokio::task::JoinHandle<()> {
        let alive = WorkerAlive::new(&self.queue);
        tokio::spawn(async move {
            let _alive = alive;
            self.run().await;
        })
    }

    /// Runs until the queue is stopped.
    pub async fn run(self) {
        while !self.queue.is_stopping() {
            match self.try_execute().await {
                Ok(ExecutionOutcome::TaskCompleted) => {}
                Ok(ExecutionOutcome::EmptyQueue) => {
                    let notified = self.queue.inner.wake.notified();
                    if self.queue.is_stopping() {
                        break;
                    }
                    let _ = tokio::time::timeout(Duration::from_secs(1), notified).await;
                }
                Err(err) => {
                    tracing::error!(worker = self.index, cause = ?err, "worker error; retrying shortly");
                    tokio::time::sleep(Duration::from_secs(1)).await;
                }
            }
        }
        tracing::debug!(worker = self.index, "worker stopped");
    }

    /// Claims one job and runs it to an end.
    ///
    /// # Errors
    /// Database or data-folder errors outside a job's own failure.
    pub async fn try_execute(&self) -> anyhow::Result<ExecutionOutcome> {
        let Some(job) = db::jobs::claim(&self.db).await? else {
            return Ok(ExecutionOutcome::EmptyQueue);
        };
        self.queue.publish(&job.id);
        let span = tracing::info_span!("job", job.id = %job.id, map.id = %job.map_id, attempt = job.attempts, worker = self.index);
        let id = job.id.clone();
        let result = tracing::Instrument::instrument(self.execute(job), span).await;
        self.queue.lock_cancels().remove(&id);
        self.queue.publish(&id);
        result.map(|()| ExecutionOutcome::TaskCompleted)
    }

    async fn execute(&self, job: JobRow) -> anyhow::Result<()> {
        tracing::info!("job started");
        let Some(map) = db::maps::get(&self.db, &job.map_id).await? else {
            db::jobs::finish(&self.db, &job.id, "cancelled", Some("the map was deleted")).await?;
            return Ok(());
        };
        let cancel = Arc::new(AtomicBool::new(job.cancel_requested));
        self.queue.lock_cancels().insert(job.id.clone(), Arc::clone(&cancel));
        let results = self.config.data_dir.join("results");
        let tmp_dir = results.join(format!("{}.tmp", job.id));
        let final_dir = results.join(&job.id);
        let _ = std::fs::remove_dir_all(&tmp_dir);
        std::fs::create_dir_all(&tmp_dir).context("creating the result folder")?;

        let input = match RunInput::from_job(&job, &map, &self.config, tmp_dir.clone()) {
            Ok(input) => input,
            Err(message) => {
                db::jobs::finish(&self.db, &job.id, "failed", Some(&message)).await?;
                return Ok(());
            }
        };
        let outcome = self.run_on_thread(&job.id, input, cancel).await?;
        match outcome {
            Ok(output) => self.commit(&job, &output, &tmp_dir, &final_dir).await,
            Err(RunError::Cancelled) if self.queue.is_stopping() => {
                let _ = std::fs::remove_dir_all(&tmp_dir);
                db::jobs::requeue(&self.db, &job.id).await?;
                tracing::info!("job stopped at a checkpoint for shutdown; re-queued");
                Ok(())
            }
            Err(RunError::Cancelled) => {
                let _ = std::fs::remove_dir_all(&tmp_dir);
                db::jobs::finish(&self.db, &job.id, "cancelled", Some("cancelled on request")).await?;
                tracing::info!("job cancelled");
                Ok(())
            }
            Err(RunError::Failed(message)) => {
                let _ = std::fs::remove_dir_all(&tmp_dir);
                db::jobs::finish(&self.db, &job.id, "failed", Some(&message)).await?;
                tracing::warn!(error = %message, "job failed");
                Ok(())
            }
        }
    }

    /// Runs the pipeline on its own thread and relays its progress.
    async fn run_on_thread(
        &self,
        job_id: &str,
        input: RunInput,
        cancel: Arc<AtomicBool>,
    ) -> anyhow::Result<Result<pipeline::RunOutput, RunError>> {
        let (progress_tx, mut progress_rx) = mpsc::unbounded_channel::<(String, f64, String)>();
        let (done_tx, done_rx) = oneshot::channel();
        let stopping = Arc::clone(&self.queue.inner.stopping);
        // The job's span, so the pipeline thread's logs carry the job and map ids.
        let span = tracing::Span::current();
        let low = self.config.job_priority == JobPriority::Low;
        std::thread::Builder::new()
            .name(format!("orchard-job-{}", self.index))
            .spawn(move || {
                let _entered = span.enter();
                if low && let Err(e) = super::priority::lower_current_thread() {
                    tracing::warn!(cause = %e, "could not lower the job thread's priority");
                }
                let progress = move |stage: &str, overall: f64, timings: String| {
                    let _ = progress_tx.send((stage.to_owned(), overall, timings));
                    !cancel.load(Ordering::SeqCst) && !stopping.load(Ordering::SeqCst)
                };
                let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| pipeline::run(&input, &progress)))
                    .unwrap_or_else(|_| Err(RunError::Failed("the pipeline panicked (a bug; it has been logged)".into())));
                let _ = done_tx.send(result);
            })
            .context("starting a pipeline thread")?;
        let mut last = (String::new(), -1.0_f64);
        while let Some((stage, overall, timings)) = progress_rx.recv().await {
            if stage != last.0 {
                tracing::info!(stage = %stage, "stage started");
            }
            if stage != last.0 || overall - last.1 >= 0.01 {
                db::jobs::set_progress(&self.db, job_id, &stage, overall, &timings).await?;
                self.queue.publish(job_id);
                last = (stage, overall);
            }
        }
        done_rx.await.context("the pipeline thread ended without a result")
    }

    /// Moves the result files into place, then writes the version, its
    /// records and the job's success in one transaction.
    async fn commit(&self, job: &JobRow, out: &pipeline::RunOutput, tmp: &PathBuf, dest: &PathBuf) -> anyhow::Result<()> {
        let _ = std::fs::remove_dir_all(dest);
        std::fs::rename(tmp, dest).context("moving the results into place")?;
        let result_dir = format!("results/{}", job.id);
        let record = db::results::NewVersion {
            map_id: &job.map_id,
            job_id: &job.id,
            etag: &out.etag,
            detector: &out.detector,
            params: &job.params,
            result_dir: &result_dir,
            graph: &out.graph_json,
            report: &out.report,
            trees: &out.trees,
            rows: &out.rows,
            nodes: &out.nodes,
            edges: &out.edges,
        };
        let mut tx = self.db.begin().await?;
        let version = match db::results::commit_version(&mut tx, &record).await {
            Ok(v) => v,
            Err(sqlx::Error::Database(e)) if e.is_foreign_key_violation() => {
                drop(tx);
                let _ = std::fs::remove_dir_all(dest);
                db::jobs::finish(&self.db, &job.id, "cancelled", Some("the map was deleted")).await?;
                return Ok(());
            }
            Err(e) => return Err(e.into()),
        };
        if db::jobs::succeed(&mut *tx, &job.id, version, &out.timings_json).await? == 0 {
            // Cancelled or deleted meanwhile: the transaction rolls back on drop.
            drop(tx);
            let _ = std::fs::remove_dir_all(dest);
            return Ok(());
        }
        // Without this the version, its records and the job's success are dropped together.
        tx.commit().await?;
        self.metrics.observe_stages(&out.timings);
        self.graphs.refresh(&self.db, &job.map_id).await?;
        tracing::info!(version, trees = out.trees.len(), "job succeeded");
        Ok(())
    }
}
