//! An ordered parallel map that stops early: the items of a batch are worked on by the current
//! rayon pool, and their results are handed to the caller one by one in item order, so that a
//! caller that has what it needs after item k leaves the rest undone.
//!
//! # Why not `par_iter().map().collect()`
//! A collected map finishes the whole batch before the caller sees any of it. When `infer`
//! needs 3 more grasps and a batch holds 16 placements, that refines all 16 (at up to 0.3 s
//! each on a large box) to use 4 or 5 of them.
//!
//! # Determinism
//! Threads take items in index order from one counter, and `consume` sees result k only after
//! results 0 … k − 1, always on the calling thread. What `consume` sees therefore depends on
//! the items alone, never on the thread count or the timing. Items past the stopping point
//! that were already taken are finished, and their results dropped unseen.

use std::ops::ControlFlow;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;

/// `work` on every item of `items`, on the current rayon pool, feeding each `(index, result)` to `consume` in index order on the calling thread, until
/// `consume` breaks or the items end. No item is taken once `consume` has broken. Returns
/// whether `consume` broke.
///
/// ```
/// use dexgrasp::parallel::ordered_until;
/// use std::ops::ControlFlow;
///
/// let mut seen = Vec::new();
/// let broke = ordered_until(&[1, 2, 3, 4, 5], |x| x * 10, |k, y| {
///     seen.push((k, y));
///     if y >= 30 { ControlFlow::Break(()) } else { ControlFlow::Continue(()) }
/// });
/// assert!(broke.is_break());
/// assert_eq!(seen, [(0, 10), (1, 20), (2, 30)]);
/// ```
pub fn ordered_until<T, R>(
    items: &[T],
    work: impl Fn(&T) -> R + Sync,
    mut consume: impl FnMut(usize, R) -> ControlFlow<()>,
) -> ControlFlow<()>
where
    T: Sync,
    R: Send,
{
    let n = items.len();
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let mut pending: Vec<Option<R>> = (0..n).map(|_| None).collect();
    let mut cursor = 0;
    let mut flow = ControlFlow::Continue(());
    rayon::in_place_scope(|s| {
        let (tx, rx) = mpsc::channel::<(usize, R)>();
        // Called from outside the pool, the calling thread only consumes, so that it sees a
        // break as soon as its result is in. On one of the pool's threads it works too: the
        // helpers could not all run otherwise (on a pool of one, none would). One item, or
        // one thread, needs no helper.
        let inside = rayon::current_thread_index().is_some();
        let threads = rayon::current_num_threads();
        let caller_works = inside || threads <= 1 || n <= 1;
        let helpers = if caller_works {
            (threads - 1).min(n.saturating_sub(1))
        } else {
            threads.min(n)
        };
        for _ in 0..helpers {
            let tx = tx.clone();
            let (next, stop, work) = (&next, &stop, &work);
            s.spawn(move |_| {
                while !stop.load(Ordering::Relaxed) {
                    let i = next.fetch_add(1, Ordering::Relaxed);
                    if i >= n || tx.send((i, work(&items[i]))).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        'run: loop {
            while let Ok((i, r)) = rx.try_recv() {
                pending[i] = Some(r);
            }
            while let Some(r) = pending.get_mut(cursor).and_then(Option::take) {
                if consume(cursor, r).is_break() {
                    flow = ControlFlow::Break(());
                    break 'run;
                }
                cursor += 1;
            }
            if cursor == n {
                break;
            }
            // Result `cursor` is not in yet: work on the next item, or wait for a helper's
            // (every item taken is being worked on).
            let i = if caller_works {
                next.fetch_add(1, Ordering::Relaxed)
            } else {
                n
            };
            if i < n {
                pending[i] = Some(work(&items[i]));
            } else {
                match rx.recv() {
                    Ok((i, r)) => pending[i] = Some(r),
                    // Every helper has ended without sending `cursor`: one panicked, and the
                    // scope re-raises it.
                    Err(_) => break,
                }
            }
        }
        stop.store(true, Ordering::Relaxed);
    });
    flow
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicUsize;

    fn pool(threads: usize) -> rayon::ThreadPool {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
    }

    #[test]
    fn results_arrive_in_item_order_whatever_the_thread_count() {
        let items: Vec<u64> = (0..200).collect();
        // Uneven work, so that later items often finish first.
        let work = |&x: &u64| {
            let spin = (x * 7919) % 13 * 2000;
            (0..spin).fold(x, |a, b| a.wrapping_mul(31).wrapping_add(b)) % 1000 + x * 1000
        };
        let sequential: Vec<(usize, u64)> = items.iter().map(work).enumerate().collect();
        for threads in [1, 2, 3, 8] {
            let mut seen = Vec::new();
            let flow = pool(threads).install(|| {
                ordered_until(&items, work, |k, y| {
                    seen.push((k, y));
                    ControlFlow::Continue(())
                })
            });
            assert!(flow.is_continue());
            assert_eq!(seen, sequential, "{threads} threads");
        }
    }

    #[test]
    fn a_break_leaves_the_later_items_undone() {
        let items: Vec<usize> = (0..1000).collect();
        let run = |calls: &AtomicUsize| {
            let mut seen = Vec::new();
            let flow = ordered_until(
                &items,
                |&x| {
                    calls.fetch_add(1, Ordering::Relaxed);
                    std::thread::sleep(std::time::Duration::from_micros(300));
                    x
                },
                |k, x| {
                    seen.push(x);
                    if k == 9 {
                        ControlFlow::Break(())
                    } else {
                        ControlFlow::Continue(())
                    }
                },
            );
            assert!(flow.is_break());
            assert_eq!(seen, (0..10).collect::<Vec<_>>());
        };
        // From outside the pool (the caller only consumes) and from inside pools of 1 … 4.
        let calls = AtomicUsize::new(0);
        run(&calls);
        let mut counts = vec![calls.into_inner()];
        for threads in 1..=4 {
            let calls = AtomicUsize::new(0);
            pool(threads).install(|| run(&calls));
            counts.push(calls.into_inner());
        }
        // 10 are needed; the rest is what threads had taken when the break came (a few each,
        // at most, on a loaded machine), far from the 1000 a collected map would do.
        assert!(counts.iter().all(|c| (10..100).contains(c)), "{counts:?}");
        assert_eq!(counts[1], 10, "one thread does exactly what it needs");
    }

    #[test]
    fn no_items_and_one_item_run_on_the_calling_thread() {
        let mut seen = Vec::new();
        let empty: [u8; 0] = [];
        let flow = ordered_until(
            &empty,
            |&x| x,
            |_, x| {
                seen.push(x);
                ControlFlow::Continue(())
            },
        );
        assert!(flow.is_continue() && seen.is_empty());
        let caller = std::thread::current().id();
        let flow = ordered_until(
            &[5u8],
            |&x| (x, std::thread::current().id()),
            |_, r| {
                seen.push(r.0);
                assert_eq!(r.1, caller);
                ControlFlow::Continue(())
            },
        );
        assert!(flow.is_continue());
        assert_eq!(seen, [5]);
    }
}
