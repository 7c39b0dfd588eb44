//! Work spread over std threads: items are taken in order from a shared counter and every
//! result is stored at its item's index, so the output never depends on the job count.

use indicatif::ProgressBar;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// `f` applied to every item on `jobs` threads (at least one), results in item order; `bar`
/// advances once per item.
pub fn map<T: Sync, R: Send>(
    items: &[T],
    jobs: usize,
    bar: &ProgressBar,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = AtomicUsize::new(0);
    let results: Mutex<Vec<Option<R>>> = Mutex::new((0..items.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, items.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    let Some(item) = items.get(i) else { break };
                    let r = f(item);
                    results.lock().unwrap_or_else(|e| e.into_inner())[i] = Some(r);
                    bar.inc(1);
                }
            });
        }
    });
    results
        .into_inner()
        .unwrap_or_else(|e| e.into_inner())
        .into_iter()
        .map(|r| r.expect("every item was computed"))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_keep_item_order_for_any_job_count() {
        let items: Vec<u64> = (0..50).collect();
        let one = map(&items, 1, &ProgressBar::hidden(), |x| x * x);
        let four = map(&items, 4, &ProgressBar::hidden(), |x| x * x);
        assert_eq!(one, four);
        assert_eq!(one[7], 49);
        assert!(map(&[] as &[u64], 3, &ProgressBar::hidden(), |x| *x).is_empty());
    }
}
