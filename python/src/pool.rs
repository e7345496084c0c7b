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

/// One-thread pools, one per core, kept as [`POOL`] is (rebuilt after a
/// fork): for stepping many simulations side by side, each on one core,
/// without nesting every simulation's own parallel loops in one pool.
static LANES: Mutex<Option<(u32, Arc<Vec<ThreadPool>>)>> = Mutex::new(None);

/// This process's lanes, with `COVSIM_LANES=1` only (`None` otherwise, or
/// where fewer than two could be built). Not the default: on the shared
/// 2-vCPU machine, B = 16 quick and paper-control batches ran as fast or
/// faster with every simulation's loops in the one pool
/// (`python/bench/vec_env.py` compares both).
pub fn lanes() -> Option<Arc<Vec<ThreadPool>>> {
    if std::env::var_os("COVSIM_LANES").is_none_or(|v| v != "1") {
        return None;
    }
    let pid = std::process::id();
    let mut slot = LANES.lock().unwrap_or_else(|e| e.into_inner());
    if let Some((owner, l)) = slot.as_ref() {
        if *owner == pid {
            return Some(l.clone());
        }
    }
    if let Some((_, inherited)) = slot.take() {
        std::mem::forget(inherited);
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if cores < 2 {
        return None;
    }
    let pools: Vec<ThreadPool> = (0..cores)
        .map_while(|k| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .thread_name(move |_| format!("covsim-lane-{k}"))
                .build()
                .ok()
        })
        .collect();
    if pools.len() < 2 {
        return None;
    }
    let l = Arc::new(pools);
    *slot = Some((pid, l.clone()));
    Some(l)
}

/// A job for one lane.
pub type LaneJob<'a> = Box<dyn FnOnce() + Send + 'a>;

/// Run `jobs[k]` on `lanes[k]`, all at once, and return when every one has
/// ended (at most one job per lane).
pub fn on_lanes<'a>(lanes: &[ThreadPool], jobs: Vec<LaneJob<'a>>) {
    fn go<'a>(lanes: &[ThreadPool], mut jobs: std::vec::IntoIter<LaneJob<'a>>) {
        let (Some((pool, rest)), Some(job)) = (lanes.split_first(), jobs.next()) else {
            return;
        };
        pool.in_place_scope(|s| {
            s.spawn(move |_| job());
            go(rest, jobs);
        });
    }
    go(lanes, jobs.into_iter());
}
