//! Work that only fills idle cores: a job run ahead of need on a thread of its own, in
//! the lowest scheduling class where the system has one (Linux `SCHED_IDLE`: the
//! thread runs only on a core no other thread wants), so it never slows the work it
//! runs beside. Its result is taken only when it is ready by the time it is needed;
//! otherwise the caller computes it as it would have without the job (so on a machine
//! with no idle core the job changes nothing, and it can never make a caller wait).
//!
//! The job runs in a one-thread rayon pool of its own, so the parallel code inside it
//! does not queue work on the global pool that the foreground uses.

use std::sync::mpsc::{channel, Receiver};

/// A job started by [`spawn`].
pub struct IdleJob<T> {
    rx: Receiver<T>,
    /// Kept so the worker lives as long as the job is wanted (dropping the pool lets the
    /// job finish and its thread exit; nothing waits for it).
    _pool: rayon::ThreadPool,
}

impl<T> IdleJob<T> {
    /// The job's result if it has finished, else `None` (and the job is abandoned: it
    /// runs on in idle time and its result is dropped).
    pub fn ready(self) -> Option<T> {
        self.rx.try_recv().ok()
    }

    /// Waits for the job's result (for tests; a caller that has other work should use
    /// [`IdleJob::ready`]). `None` if the job panicked.
    pub fn wait(self) -> Option<T> {
        self.rx.recv().ok()
    }
}

/// Starts `f` on a thread of its own at idle priority ([`lower_to_idle`]); `None` when
/// the thread cannot be started (the caller then computes the result itself).
pub fn spawn<T, F>(name: &str, f: F) -> Option<IdleJob<T>>
where
    T: Send + 'static,
    F: FnOnce() -> T + Send + 'static,
{
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .thread_name({
            let name = name.to_string();
            move |_| name.clone()
        })
        .start_handler(|_| lower_to_idle())
        .build()
        .ok()?;
    let (tx, rx) = channel();
    pool.spawn(move || {
        let _ = tx.send(f());
    });
    Some(IdleJob { rx, _pool: pool })
}

/// Moves the calling thread to the idle scheduling class (Linux), elsewhere to the
/// lowest priority; when the system refuses, it keeps its priority (the job then
/// competes like any thread, and its result is still taken only when ready).
pub fn lower_to_idle() {
    use thread_priority::ThreadPriority;
    #[cfg(target_os = "linux")]
    let done = {
        use thread_priority::unix::{
            set_thread_priority_and_policy, thread_native_id, NormalThreadSchedulePolicy,
            ThreadSchedulePolicy,
        };
        set_thread_priority_and_policy(
            thread_native_id(),
            ThreadPriority::Min,
            ThreadSchedulePolicy::Normal(NormalThreadSchedulePolicy::Idle),
        )
    };
    #[cfg(not(target_os = "linux"))]
    let done = thread_priority::set_current_thread_priority(ThreadPriority::Min);
    if let Err(e) = done {
        log::debug!("idle job: lowest priority refused ({e:?}); normal priority");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A job's result comes back whole, and a job not yet finished gives `None` from
    /// `ready` (the caller's cue to compute it itself).
    #[test]
    fn a_job_gives_its_result_once_finished_and_none_before() {
        let job = spawn("idle-test", || (1..=1000u64).sum::<u64>()).expect("a thread");
        assert_eq!(job.wait(), Some(500_500));
        let (go_tx, go_rx) = channel::<()>();
        let slow = spawn("idle-test", move || {
            go_rx.recv().ok();
            7
        })
        .expect("a thread");
        assert_eq!(slow.ready(), None);
        drop(go_tx);
    }

    /// Parallel code inside a job runs in the job's own one-thread pool.
    #[test]
    fn a_job_runs_in_its_own_one_thread_pool() {
        let job = spawn("idle-test", rayon::current_num_threads).expect("a thread");
        assert_eq!(job.wait(), Some(1));
    }
}
