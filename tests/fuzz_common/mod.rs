//! A small seeded mutator for the parser fuzz tests, and an allocator that measures what one
//! input costs.
//!
//! Each fuzz test binary installs [`CountingAlloc`] as its global allocator, then feeds a
//! parser thousands of variants of a valid file: truncated, bit-flipped, bytes inserted or
//! deleted, lines repeated, and numeric fields replaced by hostile values (NaN, ±∞, 0, −1,
//! huge). Every variant must give `Ok` or a typed error: a panic, or an allocation peak over
//! the bound, fails the test and names the seed and variant, so it reproduces exactly.
#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::alloc::{GlobalAlloc, Layout, System};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The system allocator, counting live bytes and their peak; a request that would take live
/// bytes past [`HARD_LIMIT`] fails (null), so a runaway parser aborts instead of swapping.
pub struct CountingAlloc;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);
static FUZZ_LOCK: Mutex<()> = Mutex::new(());

/// Live bytes beyond which allocation fails outright.
pub const HARD_LIMIT: usize = 2 << 30;

unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
        if live > HARD_LIMIT {
            LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
            return std::ptr::null_mut();
        }
        PEAK.fetch_max(live, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            let grow = new_size - layout.size();
            let live = LIVE.fetch_add(grow, Ordering::Relaxed) + grow;
            if live > HARD_LIMIT {
                LIVE.fetch_sub(grow, Ordering::Relaxed);
                return std::ptr::null_mut();
            }
            PEAK.fetch_max(live, Ordering::Relaxed);
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Resets the peak to the bytes live now and returns that baseline.
pub fn reset_peak() -> usize {
    let live = LIVE.load(Ordering::Relaxed);
    PEAK.store(live, Ordering::Relaxed);
    live
}

/// Peak live bytes since the last [`reset_peak`].
pub fn peak() -> usize {
    PEAK.load(Ordering::Relaxed)
}

/// Hostile replacements for a numeric field.
const HOSTILE: &[&str] = &[
    "nan",
    "NaN",
    "inf",
    "-inf",
    "0",
    "-1",
    "-0",
    "1e308",
    "-1e308",
    "3000000",
    "4000000000",
    "18446744073709551616",
    "2147483648",
    "1e-320",
    "",
    "x",
];

/// One variant of `valid`, chosen by `rng`.
pub fn mutate(valid: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let mut v = valid.to_vec();
    let rounds = 1 + rng.random_range(0..3);
    for _ in 0..rounds {
        if v.is_empty() {
            v.push(rng.random());
            continue;
        }
        match rng.random_range(0..7) {
            0 => v.truncate(rng.random_range(0..v.len())),
            1 => {
                let i = rng.random_range(0..v.len());
                v[i] ^= 1 << rng.random_range(0..8);
            }
            2 => {
                let i = rng.random_range(0..=v.len());
                let n = rng.random_range(1..8);
                for _ in 0..n {
                    v.insert(i, rng.random());
                }
            }
            3 => {
                let i = rng.random_range(0..v.len());
                let n = rng.random_range(1..16).min(v.len() - i);
                v.drain(i..i + n);
            }
            4 => v = repeat_line(&v, rng),
            _ => v = replace_number(&v, rng),
        }
    }
    v
}

/// Repeats or drops one line.
fn repeat_line(v: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let lines: Vec<&[u8]> = v.split_inclusive(|&b| b == b'\n').collect();
    let k = rng.random_range(0..lines.len());
    let mut out = Vec::with_capacity(v.len() * 2);
    for (i, line) in lines.iter().enumerate() {
        if i == k && rng.random_bool(0.5) {
            continue;
        }
        out.extend_from_slice(line);
        if i == k {
            for _ in 0..rng.random_range(1..4) {
                out.extend_from_slice(line);
            }
        }
    }
    out
}

/// Replaces one number-like token (digits, sign, dot, exponent) by a hostile value.
fn replace_number(v: &[u8], rng: &mut ChaCha8Rng) -> Vec<u8> {
    let is_num = |b: u8| b.is_ascii_digit() || matches!(b, b'-' | b'+' | b'.' | b'e' | b'E');
    let mut starts = Vec::new();
    let mut i = 0;
    while i < v.len() {
        if v[i].is_ascii_digit() && (i == 0 || !is_num(v[i - 1])) {
            starts.push(i);
        }
        i += 1;
    }
    if starts.is_empty() {
        return v.to_vec();
    }
    let s = starts[rng.random_range(0..starts.len())];
    let s = if s > 0 && v[s - 1] == b'-' { s - 1 } else { s };
    let mut e = s;
    while e < v.len() && is_num(v[e]) {
        e += 1;
    }
    let mut out = v[..s].to_vec();
    out.extend_from_slice(HOSTILE[rng.random_range(0..HOSTILE.len())].as_bytes());
    out.extend_from_slice(&v[e..]);
    out
}

/// Feeds `parse` `count` variants of each of `valid` (seeded by `seed`) and fails on the first
/// panic, or the first variant whose allocation peak exceeds `max_bytes`, naming it.
///
/// `parse` returns whether the variant parsed (`Ok`); an `Err` must be a typed error, which the
/// caller checks by its type. Returns how many variants parsed, so a test can check that the
/// mutator is not only producing garbage.
pub fn fuzz<F>(
    name: &str,
    valid: &[&[u8]],
    seed: u64,
    count: usize,
    max_bytes: usize,
    parse: F,
) -> usize
where
    F: Fn(&[u8]) -> bool,
{
    // One fuzz run at a time per binary: the peak counter and the panic hook are global.
    let _serial = FUZZ_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(|_| {}));
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut parsed = 0;
    let mut failure = None;
    for i in 0..count {
        let base = valid[i % valid.len()];
        let input = mutate(base, &mut rng);
        let before = reset_peak();
        let outcome = catch_unwind(AssertUnwindSafe(|| parse(&input)));
        let used = peak().saturating_sub(before);
        match outcome {
            Ok(ok) if used <= max_bytes => parsed += usize::from(ok),
            Ok(_) => failure = Some((i, input, format!("allocated {used} bytes"))),
            Err(_) => failure = Some((i, input, "panicked".to_string())),
        }
        if failure.is_some() {
            break;
        }
    }
    std::panic::set_hook(previous);
    if let Some((i, input, what)) = failure {
        let path = std::env::temp_dir().join(format!("fuzz-{name}-{seed}-{i}.bin"));
        let _ = std::fs::write(&path, &input);
        panic!(
            "{name}: variant {i} (seed {seed}) {what}; input saved to {}",
            path.display()
        );
    }
    parsed
}
