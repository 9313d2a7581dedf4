//! Per-item work on every core: the UAVs' searches and smoothings, the graph's edge checks
//! and the missions' timing are independent per item, and the results come back in item
//! order whatever the thread count, so a plan is the same on one core or many. Pure
//! computation on scoped threads: no runtime, no global pool. May import: nothing of the
//! crate (the bottom layer).

use std::sync::atomic::{AtomicUsize, Ordering};

/// Below this much work (items x `weight`, in graph nodes) threads cost more than they save.
pub const MIN_PARALLEL_WORK: usize = 20_000;

/// `f` on every item, in order; on up to `available_parallelism` threads when `work` (an
/// estimate of the total effort) is large enough.
pub fn par_map<T: Sync, R: Send>(items: &[T], work: usize, f: impl Fn(&T) -> R + Sync) -> Vec<R> {
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get()).min(items.len());
    if threads <= 1 || work < MIN_PARALLEL_WORK {
        return items.iter().map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let mut out: Vec<(usize, R)> = std::thread::scope(|s| {
        let workers: Vec<_> = (0..threads)
            .map(|_| {
                s.spawn(|| {
                    let mut mine = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        let Some(item) = items.get(i) else { break };
                        mine.push((i, f(item)));
                    }
                    mine
                })
            })
            .collect();
        workers.into_iter().flat_map(|w| w.join().expect("a planning thread panicked")).collect()
    });
    out.sort_unstable_by_key(|x| x.0);
    out.into_iter().map(|x| x.1).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_keep_the_order_of_the_items() {
        let items: Vec<u64> = (0..100).collect();
        let out = par_map(&items, MIN_PARALLEL_WORK, |&x| x * x);
        assert_eq!(out, items.iter().map(|x| x * x).collect::<Vec<_>>());
        assert_eq!(par_map(&items, 0, |&x| x + 1)[99], 100);
        assert!(par_map(&[] as &[u64], MIN_PARALLEL_WORK, |&x| x).is_empty());
    }
}
