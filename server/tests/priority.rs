//! Pipeline work runs below the API's priority (`--job-priority low`, the
//! default): the job thread and the rayon pool it uses. Its own test binary,
//! so no other test builds the process-wide pool first.

use orchard_server::service::config::JobPriority;
use orchard_server::service::priority::{current_thread_nice, init_pipeline_pool, lower_current_thread};

#[test]
fn job_threads_and_the_pipeline_pool_run_at_the_lowest_priority() {
    let before = current_thread_nice().expect("this test reads the nice value from /proc (Linux)");
    assert!(before < 19, "the test runner already runs at nice {before}");
    let lowered = std::thread::spawn(|| {
        lower_current_thread().expect("lowering a thread's priority needs no privilege");
        current_thread_nice()
    })
    .join()
    .expect("thread");
    assert_eq!(lowered, Some(19));
    assert_eq!(current_thread_nice(), Some(before), "only the thread that asked is lowered");

    init_pipeline_pool(JobPriority::Low);
    let pool: Vec<Option<i32>> = rayon::broadcast(|_| current_thread_nice());
    assert!(!pool.is_empty());
    assert!(pool.iter().all(|n| *n == Some(19)), "pool threads at {pool:?}");
}
