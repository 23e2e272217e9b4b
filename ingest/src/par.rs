//! One shared work queue for the crate's parallel loops (files, sessions, streams,
//! windows): workers take the next index as they finish, so every core stays busy to the
//! end however uneven the jobs.

/// Runs `job` for `0..n` on `threads` workers (default: every core), results in index
/// order. A panicking job is a bug: the panic is resumed on the caller's thread.
pub fn parallel<T: Send>(
    threads: Option<usize>,
    n: usize,
    job: impl Fn(usize) -> T + Sync,
) -> Vec<T> {
    let threads = threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, std::num::NonZero::get))
        .min(n)
        .max(1);
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut out: Vec<(usize, T)> = std::thread::scope(|scope| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        if i >= n {
                            break;
                        }
                        done.push((i, job(i)));
                    }
                    done
                })
            })
            .collect();
        workers
            .into_iter()
            .flat_map(|w| w.join().unwrap_or_else(|p| std::panic::resume_unwind(p)))
            .collect()
    });
    out.sort_by_key(|(i, _)| *i);
    out.into_iter().map(|(_, t)| t).collect()
}
