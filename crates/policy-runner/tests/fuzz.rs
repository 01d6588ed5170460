//! A short run of the mutation fuzzer (`examples/fuzz.rs` runs it long): no panic, no broken
//! invariant, and the mutations reach both the refusals and the accepted paths.

use policy_runner::fuzz::{fuzz, seed_files};
use policy_runner::weights::Field;
use policy_runner::Policy;

#[test]
fn short_fuzz_run() {
    let r = fuzz(20_000, 0xF022);
    assert_eq!(r.iterations, 20_000);
    assert!(r.weights_rejected > 1_000, "{r:?}");
    assert!(r.weights_accepted > 100, "{r:?}");
    assert!(r.decisions > 0 && r.fallbacks > 0, "{r:?}");
    assert!(r.log_lines_accepted > 100 && r.log_lines_rejected > 100, "{r:?}");
    let period = Field::ALL.iter().position(|f| *f == Field::ControlPeriodS).unwrap();
    assert!(r.refused_by_field[period] > 0, "{r:?}");
}

#[test]
fn the_seeds_are_valid_and_declare_their_periods() {
    let mut p = Box::new(Policy::new());
    let periods: Vec<f64> = seed_files()
        .iter()
        .map(|b| {
            p.load(b).unwrap();
            p.control_period_s()
        })
        .collect();
    assert_eq!(periods, [0.001, 0.0005, 0.002, 1.0, 1e-6, 0.001]);
}

#[test]
fn the_fuzzer_is_deterministic() {
    assert_eq!(fuzz(2_000, 5), fuzz(2_000, 5));
}
