//! A short run of the mutation fuzzer (`examples/fuzz.rs` runs it long): no panic, no broken
//! invariant, and the mutations reach both the refusals and the accepted paths.

use policy_runner::fuzz::fuzz;

#[test]
fn short_fuzz_run() {
    let r = fuzz(20_000, 0xF022);
    assert_eq!(r.iterations, 20_000);
    assert!(r.weights_rejected > 1_000, "{r:?}");
    assert!(r.weights_accepted > 100, "{r:?}");
    assert!(r.decisions > 0 && r.fallbacks > 0, "{r:?}");
    assert!(r.log_lines_accepted > 100 && r.log_lines_rejected > 100, "{r:?}");
}

#[test]
fn the_fuzzer_is_deterministic() {
    assert_eq!(fuzz(2_000, 5), fuzz(2_000, 5));
}
