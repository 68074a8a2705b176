//! Pipeline work at a lower CPU priority than the API.
//!
//! A job keeps both cores busy for seconds to minutes (the cloth filter's
//! threads, the detector's batches). At the same priority as the runtime's
//! threads, route queries wait behind it: p99 rose to 72 ms at 5000
//! requests/s on the 2-core machine. With [`JobPriority::Low`] the job's
//! own thread and the rayon pool it fans out to run at the lowest normal
//! priority (nice 19 on Linux), so the scheduler serves requests first and
//! gives the job every cycle left over. The `thread-priority` crate does the
//! system call (the workspace forbids `unsafe`).

use std::sync::Once;

use thread_priority::ThreadPriority;

use super::config::JobPriority;

/// Lowers the calling thread to the lowest normal priority.
///
/// # Errors
/// The system's refusal, in words.
pub fn lower_current_thread() -> Result<(), String> {
    ThreadPriority::Min.set_for_current().map_err(|e| format!("{e:?}"))
}

/// Sets up the process-wide rayon pool the pipeline uses so that its threads
/// run at `priority`. The pool is built once per process; later calls (and a
/// pool some other code built first) are left as they are, and said so.
pub fn init_pipeline_pool(priority: JobPriority) {
    static INIT: Once = Once::new();
    if priority != JobPriority::Low {
        return;
    }
    INIT.call_once(|| {
        let built = rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("orchard-pipeline-{i}"))
            .start_handler(|_| {
                if let Err(e) = lower_current_thread() {
                    tracing::warn!(cause = %e, "could not lower a pipeline thread's priority");
                }
            })
            .build_global();
        if let Err(e) = built {
            tracing::warn!(cause = %e, "the thread pool was built before the service started; pipeline threads keep their priority");
        }
    });
}

/// The nice value of the calling thread (Linux, from `/proc`), for tests.
#[must_use]
pub fn current_thread_nice() -> Option<i32> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the command name (which may hold spaces) start after its ")".
    let rest = stat.rsplit_once(')')?.1;
    rest.split_whitespace().nth(16)?.parse().ok()
}
