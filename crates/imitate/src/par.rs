//! Persistent worker threads for the data-parallel loops (env stepping, the
//! discriminator's row split). Why not `std::thread::scope`: spawning two OS
//! threads and joining them costs about 95 µs on the project machine, as much
//! as a whole discriminator pass over 1000 rows, so per-call threads ate the
//! gain of the second core. A pool per thread count is built on first use and
//! lives for the process.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock};

static POOLS: OnceLock<Mutex<HashMap<usize, Arc<rayon::ThreadPool>>>> = OnceLock::new();

/// The pool with `threads` workers.
pub fn pool(threads: usize) -> Arc<rayon::ThreadPool> {
    let threads = threads.max(1);
    let mut pools = POOLS
        .get_or_init(Default::default)
        .lock()
        .expect("pool registry");
    pools
        .entry(threads)
        .or_insert_with(|| {
            Arc::new(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .thread_name(|i| format!("imitate-worker-{i}"))
                    .build()
                    .expect("worker threads start"),
            )
        })
        .clone()
}

/// Runs `op` with a scope whose spawned tasks run on the `threads`-worker
/// pool; returns when all of them are done.
pub fn scope<'s, OP>(threads: usize, op: OP)
where
    OP: FnOnce(&rayon::Scope<'s>) + Send,
{
    pool(threads).scope(op)
}
