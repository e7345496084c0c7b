//! [`drive`]: a batch's simulations as coroutines on a few threads, one per
//! core, instead of one thread each.
//!
//! A member on a thread of its own hands each ask to the server and parks
//! until the reply wakes it: two trips through the OS scheduler per member
//! and round, 11–12 µs of a member-step's 22–26 µs on a 2-vCPU VM (measured
//! on paper-control with 16 and 64 members). Here each member runs on a
//! stack of its own (a `corosensei` coroutine) on one of the driver
//! threads, and an ask suspends it (about 10 ns). A driver resumes each of
//! its live members in turn until it asks or ends, hands the server the
//! asks of all of them in one message, waits for the round, and resumes
//! each with its reply. A member's simulation code is the same as on a
//! thread of its own, and so are its answers, bit for bit: only the way an
//! ask travels differs ([`super::member`]).
//!
//! Whatever a member's body does runs on its driver's thread between two
//! of its asks, so a body must not block on other members (a barrier would
//! stall the batch: the round waits for every live member).

use std::sync::mpsc::channel;

use corosensei::stack::DefaultStack;
use corosensei::{Coroutine, CoroutineResult};

use super::member::{BatchedField, Link};
use super::{Message, Replies, Request};
use crate::error::Error;
use crate::field::gpu::group::{Ask, Reply};
use crate::field::CoverageField;

/// Bytes of a member's stack: that of a thread spawned by `std` (2 MiB),
/// doubled. Pages are mapped when first touched.
const STACK_BYTES: usize = 4 << 20;

/// The driver threads for `members` members: one per core, at most one
/// per member.
pub fn driver_threads(members: usize) -> usize {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    cores.min(members).max(1)
}

/// Run `body` once for each field of a batch and its item, each against
/// its field, on `threads` threads per cohort (of a cohort's members, the
/// `k`-th, `k + threads`-th, … on its thread `k`: a driver asks one
/// server), and then `after` with what it returned, once the member has
/// left the batch. Returns when every member has ended, with the members
/// that could not be started (no thread or stack for them) and why; those
/// have left the batch.
pub fn drive<M, R>(
    fields: Vec<BatchedField>,
    items: Vec<M>,
    threads: usize,
    body: impl Fn(M, &mut dyn CoverageField) -> R + Sync,
    after: impl Fn(R) + Sync,
) -> Vec<(M, Error)>
where
    M: Send,
{
    assert_eq!(fields.len(), items.len(), "one item per field");
    let threads = threads.max(1);
    let mut cohorts: Vec<Vec<(BatchedField, M)>> = Vec::new();
    for (field, item) in fields.into_iter().zip(items) {
        let c = field.cohort;
        if cohorts.len() <= c {
            cohorts.resize_with(c + 1, Vec::new);
        }
        cohorts[c].push((field, item));
    }
    let mut shares: Vec<Vec<(BatchedField, M)>> = Vec::new();
    for cohort in cohorts.into_iter().filter(|c| !c.is_empty()) {
        let t = threads.min(cohort.len());
        let first = shares.len();
        shares.extend((0..t).map(|_| Vec::new()));
        for (k, member) in cohort.into_iter().enumerate() {
            shares[first + k % t].push(member);
        }
    }
    let (body, after) = (&body, &after);
    std::thread::scope(|s| {
        let mut handles = Vec::new();
        let mut refused = Vec::new();
        for (d, share) in shares.into_iter().enumerate() {
            // The share travels back if the thread cannot start.
            let (tx, rx) = channel();
            let spawned = std::thread::Builder::new()
                .name(format!("covsim-gpu-driver-{d}"))
                .spawn_scoped(s, move || match rx.recv() {
                    Ok(share) => run_driver(share, body, after),
                    Err(_) => Vec::new(),
                });
            match spawned {
                Ok(h) => {
                    // The receiver is alive until the thread has it.
                    let _ = tx.send(share);
                    handles.push(h);
                }
                Err(e) => refused.extend(share.into_iter().map(|(_, item)| {
                    (
                        item,
                        Error::Other(format!("starting a GPU driver thread: {e}")),
                    )
                })),
            }
        }
        for h in handles {
            match h.join() {
                Ok(r) => refused.extend(r),
                // A member's panic is the caller's.
                Err(p) => std::panic::resume_unwind(p),
            }
        }
        refused
    })
}

/// [`drive`] for members whose results the caller wants back in order:
/// what `body` returned for each item, or the first member that could not
/// be started.
pub fn drive_collect<M, R>(
    fields: Vec<BatchedField>,
    items: Vec<M>,
    threads: usize,
    body: impl Fn(M, &mut dyn CoverageField) -> R + Sync,
) -> Result<Vec<R>, Error>
where
    M: Send,
    R: Send,
{
    let n = items.len();
    let ends = std::sync::Mutex::new((0..n).map(|_| None).collect::<Vec<Option<R>>>());
    let refused = drive(
        fields,
        items.into_iter().enumerate().collect(),
        threads,
        |(k, item), field| (k, body(item, field)),
        |(k, r)| ends.lock().unwrap_or_else(|e| e.into_inner())[k] = Some(r),
    );
    if let Some((_, e)) = refused.into_iter().next() {
        return Err(e);
    }
    let ends = ends.into_inner().unwrap_or_else(|e| e.into_inner());
    ends.into_iter()
        .map(|r| r.ok_or_else(|| Error::Gpu("a GPU batch member did not end".into())))
        .collect()
}

fn stopped() -> Error {
    Error::Gpu("the GPU batch server has stopped".into())
}

/// One driver: its members as coroutines, stepped round by round.
fn run_driver<M, R>(
    share: Vec<(BatchedField, M)>,
    body: &(impl Fn(M, &mut dyn CoverageField) -> R + Sync),
    after: &(impl Fn(R) + Sync),
) -> Vec<(M, Error)> {
    let Some(tx) = share.first().map(|(f, _)| f.leave.tx.clone()) else {
        return Vec::new();
    };
    let mut refused = Vec::new();
    let mut members = Vec::with_capacity(share.len());
    for (field, item) in share {
        let stack = match DefaultStack::new(STACK_BYTES) {
            Ok(s) => s,
            Err(e) => {
                // The field goes here: the member leaves the batch.
                refused.push((item, Error::thread("a GPU batch member's stack", e)));
                continue;
            }
        };
        let member = field.core.member;
        let run = move |y: &Link, _first: Result<Reply, Error>| {
            let r = {
                let mut f = field.driven(y);
                body(item, &mut f)
            };
            after(r);
        };
        // SAFETY: the coroutine borrows `body` and `after`, which outlive
        // this function, and owns everything else it uses. It lives in
        // `members`, a local of this function that is dropped (which runs
        // an unfinished coroutine's destructors) before this function
        // returns or unwinds past, and is never forgotten.
        let co: Coroutine<Result<Reply, Error>, Box<Ask>, ()> =
            unsafe { Coroutine::with_stack_unchecked(stack, run) };
        members.push((member, co));
    }
    let (reply_tx, reply_rx) = channel::<Replies>();
    let mut input: Vec<Option<Result<Reply, Error>>> =
        members.iter().map(|_| Some(Ok(Reply::default()))).collect();
    loop {
        let mut asks = Vec::new();
        let mut who = Vec::new();
        for (k, (member, co)) in members.iter_mut().enumerate() {
            let Some(x) = input[k].take() else {
                continue;
            };
            if let CoroutineResult::Yield(ask) = co.resume(x) {
                asks.push((*member, ask));
                who.push(k);
            }
        }
        if asks.is_empty() {
            break;
        }
        let sent = tx.send(Message {
            request: Request::Asks(asks),
            reply: Some(reply_tx.clone()),
        });
        let mut replies = match sent.map(|_| reply_rx.recv()) {
            Ok(Ok(r)) => r.into_iter(),
            _ => Vec::new().into_iter(),
        };
        for k in who {
            input[k] = Some(replies.next().unwrap_or_else(|| Err(stopped())));
        }
    }
    refused
}
