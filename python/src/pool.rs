//! The thread pool every call into covsim runs in, rebuilt in a forked child.
//!
//! rayon's global pool cannot survive `fork`: the child inherits the pool's
//! bookkeeping but none of its threads, so the first parallel loop in the
//! child waits for good on workers that do not exist (a futex wait). PyTorch,
//! SuperSuit and stable-baselines3 fork by default, so a training run that
//! forks after covsim has stepped would hang silently.
//!
//! So covsim never uses rayon's global pool from Python: [`run`] installs
//! each call in a pool of its own, kept with the id of the process that
//! built it. A process whose id differs (a forked child) builds a new pool
//! and leaks the inherited one, whose threads are gone (dropping it would
//! signal them, through locks a parent thread may have held at the fork).

use std::sync::{Arc, Mutex};

use rayon::ThreadPool;

/// The pool and the process that built it.
static POOL: Mutex<Option<(u32, Arc<ThreadPool>)>> = Mutex::new(None);

/// This process's pool (built on first use, and again after a fork);
/// `None` if no thread could be started.
pub fn pool() -> Option<Arc<ThreadPool>> {
    let pid = std::process::id();
    // A poisoned lock only means a panic elsewhere while it was held: the
    // slot is still a pool or nothing.
    let mut slot = POOL.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((owner, p)) = slot.as_ref() {
        if *owner == pid {
            return Some(p.clone());
        }
    }
    if let Some((_, inherited)) = slot.take() {
        // The parent's pool: its threads did not come along.
        std::mem::forget(inherited);
    }
    let p = Arc::new(
        rayon::ThreadPoolBuilder::new()
            .thread_name(|i| format!("covsim-{i}"))
            .build()
            .ok()?,
    );
    *slot = Some((pid, p.clone()));
    Some(p)
}

/// `f` with the GIL released, inside this process's pool: every parallel
/// loop of covsim in it runs on the pool's threads. (Where no pool can be
/// built, `f` runs on the calling thread as it is.)
pub fn run<R: Send>(py: pyo3::Python<'_>, f: impl FnOnce() -> R + Send) -> R {
    py.detach(|| match pool() {
        Some(p) => p.install(f),
        None => f(),
    })
}
