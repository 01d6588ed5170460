//! The decision loop, the weights parser, the log-line parser and the closed loop perform no
//! heap allocation: a counting global allocator wraps the system one and counts, on the
//! measuring thread only, every allocation made while the loop runs.
//!
//! `GlobalAlloc` is an `unsafe` trait, so this test file (and only it) allows `unsafe_code`;
//! the implementation just forwards to `System`.
#![allow(unsafe_code)]

use mrd_core::closed_loop::ClosedLoopRun;
use mrd_core::road::RoadClass;
use policy_runner::encode::{encode_weights, random_policy};
use policy_runner::log::LogColumns;
use policy_runner::simulate::run_policy;
use policy_runner::weights::WeightType;
use policy_runner::{Policy, PolicyController};
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

// Both the switch and the count are per thread: the test harness runs tests in parallel, and
// another test's allocations must not be counted here.
thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn note() {
    if COUNTING.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|n| n.set(n.get() + 1));
    }
}

// SAFETY: every method forwards to `System` with the caller's arguments unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by `f` on this thread.
fn allocations_in(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.with(Cell::get);
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCATIONS.with(Cell::get) - before
}

const LOG: &str = "\
# a comment
time_s,run,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,action,current_a,force_n
1.0000000000000000e-3,\"C,1\",1.2345678901234567e-1,-2.5000000000000000e-2,5.0000000000000000e-1,1.0000000000000000e-3,3,1.5,12.5
2.0000000000000000e-3,C1,nan,inf,-inf,0,,,
3.0e-3,C1,-1.0,0.1,0.2,0.01,6,3.0,-100.0
";

#[test]
fn the_counter_sees_allocations() {
    assert!(allocations_in(|| drop(std::hint::black_box(vec![1u8; 10]))) >= 1);
}

#[test]
fn parse_decide_log_and_closed_loop_do_not_allocate() {
    // Everything that needs the heap happens before the measured window.
    let files: Vec<Vec<u8>> = [WeightType::F32, WeightType::Int8, WeightType::Int16]
        .iter()
        .map(|&t| encode_weights(&random_policy(&[4, 64, 64, 64, 7], t, 9)))
        .collect();
    let mut policy = Box::new(Policy::new());
    let mut observations = [[0.0f64; 4]; 64];
    for (k, o) in observations.iter_mut().enumerate() {
        let t = k as f64;
        *o = [(t * 0.37).sin() * 5.0, (t * 0.11).cos() * 0.25, (t * 0.7).sin(), (t * 0.05).cos() * 0.02];
    }
    observations[5][1] = f64::NAN;
    observations[9][3] = 1e9;

    let mut checksum = 0usize;
    let mut fallbacks = 0u64;
    let mut rows = 0usize;
    let mut recorded = 0u64;
    let n = allocations_in(|| {
        for bytes in &files {
            policy.load(bytes).expect("valid file");
            let mut c = PolicyController::new(&policy);
            for k in 0..12_000 {
                checksum = checksum.wrapping_add(c.decide(&observations[k % observations.len()]).level);
            }
            fallbacks += c.fallbacks();
        }
        assert!(policy.load(b"MRDPOLCY\x02\x00").is_err());
        policy.load(&files[0]).expect("valid file");

        let mut cols = None;
        for line in LOG.lines() {
            if line.starts_with('#') {
                continue;
            }
            match cols {
                None => cols = Some(LogColumns::parse_header(line).expect("header")),
                Some(ref c) => {
                    let row = c.parse_row(line).expect("row");
                    rows += 1;
                    checksum = checksum.wrapping_add(row.action.unwrap_or(0) as usize);
                }
            }
        }
        if let Some(c) = &cols {
            assert!(c.parse_row("1,2,x,4,5,6,7,8,9").is_err());
        }

        let mut run = ClosedLoopRun::with_defaults(RoadClass::C, 20.0, 1).expect("defaults");
        let mut c = PolicyController::new(&policy);
        let summary = run_policy(&mut c, &mut run, 500, |_| Ok::<(), ()>(())).expect("no divergence");
        recorded = summary.recorded_steps;
    });
    assert_eq!(n, 0, "{n} heap allocations in the decision loop");
    assert_eq!(rows, 3);
    assert_eq!(recorded, 500);
    assert!(fallbacks > 0 && checksum > 0);
}
