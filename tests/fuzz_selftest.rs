//! The fuzz mutator itself: variants differ from the input, repeat for a seed, and a panicking
//! or memory-hungry parser is caught and named.

mod fuzz_common;

use fuzz_common::{fuzz, mutate, CountingAlloc};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const VALID: &[u8] = b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

#[test]
fn variants_repeat_for_a_seed_and_differ_from_the_input() {
    let a: Vec<Vec<u8>> = {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        (0..200).map(|_| mutate(VALID, &mut rng)).collect()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let b: Vec<Vec<u8>> = (0..200).map(|_| mutate(VALID, &mut rng)).collect();
    assert_eq!(a, b);
    let changed = a.iter().filter(|v| v.as_slice() != VALID).count();
    assert!(changed > 180, "only {changed} of 200 variants differ");
    assert!(a
        .iter()
        .any(|v| std::str::from_utf8(v).is_ok_and(|s| s.contains("nan"))));
}

#[test]
fn a_panicking_parser_is_caught_and_named() {
    let r = std::panic::catch_unwind(|| {
        fuzz("selftest", &[VALID], 1, 1000, 1 << 20, |v| {
            assert!(!v.contains(&b'x'), "x found");
            true
        })
    });
    let message = *r.expect_err("must fail").downcast::<String>().unwrap();
    assert!(message.contains("selftest: variant"), "{message}");
}

#[test]
fn a_memory_hungry_parser_is_caught() {
    let r = std::panic::catch_unwind(|| {
        fuzz("hungry", &[VALID], 1, 10, 1 << 20, |v| {
            let big = vec![1u8; (64 << 20) + v.len()];
            big[v.len()] == 1
        })
    });
    let message = *r.expect_err("must fail").downcast::<String>().unwrap();
    assert!(message.contains("allocated"), "{message}");
    assert_eq!(fuzz("quiet", &[VALID], 1, 100, 1 << 20, |_| true), 100);
}
