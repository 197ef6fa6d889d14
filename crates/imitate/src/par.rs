//! Persistent worker threads for the data-parallel loops (env stepping, the
//! discriminator's row split, PPO's policy and value steps).
//!
//! Why not `std::thread::scope`: spawning two OS threads and joining them
//! costs about 95 µs on the project machine, as much as a whole
//! discriminator pass over 1000 rows. Why not a sleeping pool either (rayon,
//! which this replaced): on a virtual machine, waking a parked thread on an
//! idle vCPU takes tens to hundreds of µs, and a discriminator update has
//! four parallel sections, so the second core bought only 1.3×. Here the
//! calling thread runs a share of the tasks itself, and the workers spin for
//! a while after each job before they park, so back-to-back sections (the
//! normal case in a training iteration) start in well under a microsecond.
//! A pool per thread count is built on first use and lives for the process.

use std::collections::HashMap;
use std::panic::{catch_unwind, resume_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Condvar, Mutex, OnceLock};
use std::time::{Duration, Instant};

/// How long an idle worker spins before it parks: longer than the serial
/// stretches inside a training iteration, short enough that a finished or
/// paused run stops burning the core at once.
const SPIN: Duration = Duration::from_millis(5);

type Task<'s> = Box<dyn FnOnce() + Send + 's>;

thread_local! {
    /// Set while this thread runs a task of a section.
    static IN_TASK: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Collects the tasks of one parallel section (see [`scope`]).
pub struct Scope<'s> {
    tasks: Vec<Task<'s>>,
}

impl<'s> Scope<'s> {
    /// Adds a task; it may borrow anything that outlives the section.
    pub fn spawn(&mut self, f: impl FnOnce() + Send + 's) {
        self.tasks.push(Box::new(f));
    }
}

/// Runs the tasks that `op` spawns on up to `threads` threads (the calling
/// thread and `threads - 1` pool workers) and returns when all are done. A
/// panic in a task is re-raised here after the others have finished.
pub fn scope<'s, OP>(threads: usize, op: OP)
where
    OP: FnOnce(&mut Scope<'s>),
{
    let mut sc = Scope { tasks: Vec::new() };
    op(&mut sc);
    let tasks = sc.tasks;
    // A section inside a task runs inline: the pool is busy with the outer one.
    if threads <= 1 || tasks.len() <= 1 || IN_TASK.get() {
        tasks.into_iter().for_each(|t| t());
        return;
    }
    // SAFETY: only the lifetime is erased. Every task has run (and been
    // dropped) before `run` returns: it waits for `done == n`, also when a
    // task panics (the panic is caught and counted).
    let tasks: Vec<Task<'static>> = unsafe { std::mem::transmute(tasks) };
    pool(threads).run(tasks, || {});
}

/// Runs `local` on the calling thread (it need not be `Send`) while `remote`
/// runs on a pool worker, and returns when both are done; with one thread,
/// `local` first and then `remote`.
pub fn join<'s, A, B>(threads: usize, remote: A, local: B)
where
    A: FnOnce() + Send + 's,
    B: FnOnce(),
{
    if threads <= 1 || IN_TASK.get() {
        local();
        remote();
        return;
    }
    let task: Task<'s> = Box::new(remote);
    // SAFETY: as in `scope`: `run` returns only after the task has run.
    let task: Task<'static> = unsafe { std::mem::transmute(task) };
    pool(threads).run(vec![task], local);
}

/// One parallel section: tasks are claimed by index, each by one thread.
struct Job {
    tasks: Vec<Mutex<Option<Task<'static>>>>,
    next: AtomicUsize,
    done: AtomicUsize,
    panic: Mutex<Option<Box<dyn std::any::Any + Send>>>,
    /// The caller's matrix-product precision, which its tasks run at.
    precision: crate::nn::linalg::Precision,
}

impl Job {
    /// Claims and runs tasks until none is left.
    fn work(&self) {
        crate::nn::linalg::inherit_precision(self.precision);
        loop {
            let i = self.next.fetch_add(1, Ordering::Relaxed);
            let Some(slot) = self.tasks.get(i) else {
                return;
            };
            let task = slot.lock().unwrap_or_else(|e| e.into_inner()).take();
            if let Some(task) = task {
                IN_TASK.set(true);
                let r = catch_unwind(AssertUnwindSafe(task));
                IN_TASK.set(false);
                if let Err(p) = r {
                    *self.panic.lock().unwrap_or_else(|e| e.into_inner()) = Some(p);
                }
            }
            self.done.fetch_add(1, Ordering::Release);
        }
    }
}

/// What the workers watch: the current job and its number.
struct Shared {
    epoch: AtomicU64,
    job: Mutex<Option<Arc<Job>>>,
    wake: Condvar,
    /// Workers waiting on `wake`.
    parked: AtomicUsize,
}

/// `threads - 1` workers that help the calling thread.
pub struct Pool {
    shared: Arc<Shared>,
    /// One section at a time: callers from several threads queue here.
    running: Mutex<()>,
}

impl Pool {
    fn new(workers: usize) -> Pool {
        let shared = Arc::new(Shared {
            epoch: AtomicU64::new(0),
            job: Mutex::new(None),
            wake: Condvar::new(),
            parked: AtomicUsize::new(0),
        });
        for i in 0..workers {
            let sh = shared.clone();
            std::thread::Builder::new()
                .name(format!("imitate-worker-{i}"))
                .spawn(move || worker(&sh))
                .expect("worker threads start");
        }
        Pool {
            shared,
            running: Mutex::new(()),
        }
    }

    /// Publishes `tasks`, runs `local` here, helps with the tasks, waits.
    fn run(&self, tasks: Vec<Task<'static>>, local: impl FnOnce()) {
        let _one = self.running.lock().unwrap_or_else(|e| e.into_inner());
        let n = tasks.len();
        let job = Arc::new(Job {
            tasks: tasks.into_iter().map(|t| Mutex::new(Some(t))).collect(),
            next: AtomicUsize::new(0),
            done: AtomicUsize::new(0),
            panic: Mutex::new(None),
            precision: crate::nn::linalg::precision(),
        });
        let sh = &self.shared;
        *sh.job.lock().unwrap_or_else(|e| e.into_inner()) = Some(job.clone());
        // SeqCst on both sides of epoch / parked: a worker that is about to
        // park and this publish must not both miss each other's store.
        sh.epoch.fetch_add(1, Ordering::SeqCst);
        if sh.parked.load(Ordering::SeqCst) > 0 {
            // Take the lock so a worker between its check and its wait sees the notify.
            drop(sh.job.lock().unwrap_or_else(|e| e.into_inner()));
            sh.wake.notify_all();
        }
        IN_TASK.set(true);
        let mine = catch_unwind(AssertUnwindSafe(local));
        IN_TASK.set(false);
        job.work();
        let t0 = Instant::now();
        while job.done.load(Ordering::Acquire) < n {
            if t0.elapsed() < SPIN {
                std::hint::spin_loop();
            } else {
                std::thread::yield_now();
            }
        }
        *sh.job.lock().unwrap_or_else(|e| e.into_inner()) = None;
        let p = job.panic.lock().unwrap_or_else(|e| e.into_inner()).take();
        if let Some(p) = mine.err().or(p) {
            resume_unwind(p);
        }
    }
}

fn worker(sh: &Shared) {
    let mut seen = 0;
    loop {
        let t0 = Instant::now();
        while sh.epoch.load(Ordering::Acquire) == seen {
            if t0.elapsed() < SPIN {
                std::hint::spin_loop();
                continue;
            }
            let mut g = sh.job.lock().unwrap_or_else(|e| e.into_inner());
            sh.parked.fetch_add(1, Ordering::SeqCst);
            while sh.epoch.load(Ordering::SeqCst) == seen {
                g = sh.wake.wait(g).unwrap_or_else(|e| e.into_inner());
            }
            sh.parked.fetch_sub(1, Ordering::SeqCst);
        }
        seen = sh.epoch.load(Ordering::Acquire);
        let job = sh.job.lock().unwrap_or_else(|e| e.into_inner()).clone();
        if let Some(job) = job {
            job.work();
        }
    }
}

static POOLS: OnceLock<Mutex<HashMap<usize, Arc<Pool>>>> = OnceLock::new();

/// The pool that runs sections on `threads` threads.
pub fn pool(threads: usize) -> Arc<Pool> {
    let threads = threads.max(2);
    let mut pools = POOLS
        .get_or_init(Default::default)
        .lock()
        .unwrap_or_else(|e| e.into_inner());
    pools
        .entry(threads)
        .or_insert_with(|| Arc::new(Pool::new(threads - 1)))
        .clone()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_task_runs_once_and_borrows_work() {
        for threads in [1, 2, 3] {
            let mut out = vec![0usize; 37];
            for _ in 0..50 {
                scope(threads, |sc| {
                    for (i, o) in out.chunks_mut(5).enumerate() {
                        sc.spawn(move || o.iter_mut().for_each(|v| *v += i + 1));
                    }
                });
            }
            for (j, v) in out.iter().enumerate() {
                assert_eq!(*v, 50 * (j / 5 + 1), "threads {threads}");
            }
        }
    }

    #[test]
    fn a_panicking_task_is_reraised_after_the_others_finish() {
        let hits = AtomicUsize::new(0);
        let r = catch_unwind(AssertUnwindSafe(|| {
            scope(2, |sc| {
                for i in 0..4 {
                    let hits = &hits;
                    sc.spawn(move || {
                        if i == 1 {
                            panic!("task 1 fails");
                        }
                        hits.fetch_add(1, Ordering::Relaxed);
                    });
                }
            })
        }));
        assert!(r.is_err());
        assert_eq!(hits.load(Ordering::Relaxed), 3);
        // The pool still works afterwards.
        let mut v = [0; 2];
        scope(2, |sc| {
            for x in v.iter_mut() {
                sc.spawn(move || *x = 1);
            }
        });
        assert_eq!(v, [1, 1]);
    }

    #[test]
    fn a_section_inside_a_task_runs_inline() {
        let mut v = [[0; 3]; 2];
        scope(2, |sc| {
            for row in v.iter_mut() {
                sc.spawn(move || {
                    scope(2, |inner| {
                        for x in row.iter_mut() {
                            inner.spawn(move || *x = 3);
                        }
                    })
                });
            }
        });
        assert_eq!(v, [[3; 3]; 2]);
    }

    #[test]
    fn join_runs_both_sides() {
        let (mut a, mut b) = (0, 0);
        let not_send = std::rc::Rc::new(5);
        join(2, || a = 1, || b = *not_send);
        assert_eq!((a, b), (1, 5));
    }

    #[test]
    fn parked_workers_wake_up() {
        for threads in [2, 3] {
            // Run once so the pool exists, let its workers park, then check
            // that every one of them takes part again.
            scope(threads, |sc| {
                for _ in 0..threads {
                    sc.spawn(|| {});
                }
            });
            std::thread::sleep(SPIN * 3);
            let seen = Mutex::new(std::collections::HashSet::new());
            let seen = &seen;
            scope(threads, |sc| {
                for _ in 0..threads {
                    sc.spawn(move || {
                        seen.lock().unwrap().insert(std::thread::current().id());
                        // Long enough that one thread cannot take every task.
                        std::thread::sleep(Duration::from_millis(50));
                    });
                }
            });
            assert_eq!(seen.lock().unwrap().len(), threads, "threads {threads}");
        }
    }
}
