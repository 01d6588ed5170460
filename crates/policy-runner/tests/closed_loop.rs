//! The policy in mrd-core's closed loop: a constant policy gives exactly the metrics of the
//! constant-current baseline, and a logged run replays to the same decisions.

use mrd_core::closed_loop::{periods_in, ClosedLoopRun, DEFAULT_WARMUP_S};
use mrd_core::control::ConstantCurrent;
use mrd_core::damper::{MrDamper, MrDamperParams};
use mrd_core::integrate::IntegratorParams;
use mrd_core::metrics::RideMetrics;
use mrd_core::quarter_car::QuarterCarParams;
use mrd_core::road::{IsoRoad, IsoRoadParams, RoadClass};
use mrd_core::simulation::Simulation;
use policy_runner::encode::{constant_policy, encode_weights, random_policy};
use policy_runner::log::{LogColumns, OBSERVATION_COLUMNS};
use policy_runner::simulate::{closed_loop_run, integrator_for_period, run_policy};
use policy_runner::weights::WeightType;
use policy_runner::{Policy, PolicyController};

fn load(bytes: &[u8]) -> Box<Policy> {
    let mut p = Box::new(Policy::new());
    p.load(bytes).unwrap();
    p
}

/// mrd-core's constant-current simulation (what `mrd simulate constant` runs).
fn baseline(class: RoadClass, speed: f64, seed: u64, current_a: f64, steps: u64) -> RideMetrics {
    let period = IntegratorParams::default().control_period_s;
    let road = IsoRoadParams::new(class, speed, period).unwrap();
    let mut sim = Simulation::new(
        QuarterCarParams::default(),
        IntegratorParams::default(),
        MrDamper::new(MrDamperParams::default()).unwrap(),
        ConstantCurrent { current_a },
        IsoRoad::seeded(road, seed),
    );
    let mut m = RideMetrics::default();
    assert!(sim.run(periods_in(DEFAULT_WARMUP_S, period), steps, &mut m));
    m
}

#[test]
fn constant_policy_equals_the_constant_current_baseline_to_the_bit() {
    for (level, class, speed, seed) in
        [(0, RoadClass::C, 20.0, 3), (2, RoadClass::D, 20.0, 4), (6, RoadClass::B, 30.0, 1)]
    {
        let policy = load(&encode_weights(&constant_policy(&[4, 64, 64, 64, 7], level)));
        let mut run = ClosedLoopRun::with_defaults(class, speed, seed).unwrap();
        let mut c = PolicyController::new(&policy);
        let steps = 3_000;
        let s = run_policy(&mut c, &mut run, steps, |_| Ok::<(), ()>(())).unwrap();
        let want = baseline(class, speed, seed, policy.levels_a()[level], steps);
        assert_eq!(s.metrics, want, "level {level} on {class:?}");
        assert_eq!(s.metrics.summary().map(f64::to_bits), want.summary().map(f64::to_bits));
        assert_eq!((s.decisions, s.fallbacks, s.recorded_steps), (1_000 + steps, 0, steps));
        assert_eq!(s.warmup_steps, 1_000);
    }
}

#[test]
fn closed_loop_run_at_the_default_period_is_with_defaults() {
    let policy = load(&encode_weights(&random_policy(&[4, 16, 7], WeightType::Int8, 9)));
    let mut a = closed_loop_run(RoadClass::D, 20.0, 4, 0.001, 0.0).unwrap();
    let mut b = ClosedLoopRun::with_defaults(RoadClass::D, 20.0, 4).unwrap();
    let sa = run_policy(&mut PolicyController::new(&policy), &mut a, 1_500, |_| Ok::<(), ()>(())).unwrap();
    let sb = run_policy(&mut PolicyController::new(&policy), &mut b, 1_500, |_| Ok::<(), ()>(())).unwrap();
    assert_eq!(sa, sb);
    assert_eq!(integrator_for_period(0.001).unwrap(), IntegratorParams::default());
}

#[test]
fn closed_loop_run_at_another_period() {
    for (period, substeps, warmup) in [(0.002, 4, 500), (0.005, 10, 200), (0.0005, 1, 2_000), (0.0002, 1, 5_000)] {
        let integrator = integrator_for_period(period).unwrap();
        assert_eq!((integrator.control_period_s, integrator.substeps), (period, substeps));
        assert_eq!(integrator.scheme, IntegratorParams::default().scheme);
        // The constant policy equals the baseline built by hand at that period.
        let policy = load(&encode_weights(&constant_policy(&[4, 8, 7], 3)));
        let mut run = closed_loop_run(RoadClass::C, 20.0, 2, period, 0.0).unwrap();
        assert_eq!(run.warmup_steps(), warmup);
        let steps = 400;
        let s = run_policy(&mut PolicyController::new(&policy), &mut run, steps, |_| Ok::<(), ()>(())).unwrap();
        let road = IsoRoadParams::new(RoadClass::C, 20.0, period).unwrap();
        let mut sim = Simulation::new(
            QuarterCarParams::default(),
            integrator,
            MrDamper::new(MrDamperParams::default()).unwrap(),
            ConstantCurrent { current_a: policy.levels_a()[3] },
            IsoRoad::seeded(road, 2),
        );
        let mut want = RideMetrics::default();
        assert!(sim.run(periods_in(DEFAULT_WARMUP_S, period), steps, &mut want));
        assert_eq!(s.metrics, want, "period {period}");
        assert!((run.time_s() - (warmup + steps) as f64 * period).abs() < 1e-9);
    }
    assert!(integrator_for_period(0.0).is_err());
    assert!(integrator_for_period(2.0).is_err());
    assert!(closed_loop_run(RoadClass::C, 0.0, 1, 0.001, 0.0).is_err());
}

#[test]
fn closed_loop_run_with_a_coil_lag_is_the_lagged_damper() {
    // A policy that changes its current, so that the lag shows.
    let policy = load(&encode_weights(&random_policy(&[4, 16, 7], WeightType::F32, 5)));
    let run_with = |lag: f64| {
        let mut run = closed_loop_run(RoadClass::C, 20.0, 3, 0.005, lag).unwrap();
        run_policy(&mut PolicyController::new(&policy), &mut run, 600, |_| Ok::<(), ()>(())).unwrap()
    };
    let (lagged, free) = (run_with(0.01), run_with(0.0));
    assert_ne!(lagged.metrics, free.metrics, "a 10 ms lag changes the run");
    assert_eq!(lagged, run_with(0.01), "deterministic");
    // The same run built by hand on the lagged damper (the runner's loop is ClosedLoopRun's).
    let integrator = integrator_for_period(0.005).unwrap();
    let damper = MrDamper::new(MrDamperParams { current_lag_s: 0.01, ..MrDamperParams::default() }).unwrap();
    let road = IsoRoadParams::new(RoadClass::C, 20.0, 0.005).unwrap();
    let mut by_hand = ClosedLoopRun::new(
        QuarterCarParams::default(),
        integrator,
        damper,
        road,
        3,
        periods_in(DEFAULT_WARMUP_S, 0.005),
    );
    let want = run_policy(&mut PolicyController::new(&policy), &mut by_hand, 600, |_| Ok::<(), ()>(())).unwrap();
    assert_eq!(lagged, want);
    let err = closed_loop_run(RoadClass::C, 20.0, 3, 0.005, -0.01).unwrap_err();
    assert_eq!(err.field, "current_lag_s");
}

#[test]
fn falling_back_commands_the_fallback_current() {
    let mut spec = constant_policy(&[4, 8, 7], 6);
    spec.header.fallback_level = 1;
    spec.header.obs_limit = vec![1e-9; 4];
    let policy = load(&encode_weights(&spec));
    let mut run = ClosedLoopRun::with_defaults(RoadClass::C, 20.0, 2).unwrap();
    let mut c = PolicyController::new(&policy);
    let s = run_policy(&mut c, &mut run, 2_000, |_| Ok::<(), ()>(())).unwrap();
    // At rest on the road every sensor reads exactly 0, within any limit: only the first
    // decision is valid (level 6, 3 A); every later one is out of range (level 1, 0.5 A).
    assert_eq!(s.fallbacks, s.decisions - 1);
    let mut manual = ClosedLoopRun::with_defaults(RoadClass::C, 20.0, 2).unwrap();
    manual.step_with_current(3.0).unwrap();
    while manual.recorded_steps() < 2_000 {
        manual.step_with_current(0.5).unwrap();
    }
    assert_eq!(s.metrics, *manual.metrics());
}

#[test]
fn a_logged_run_replays_to_the_same_decisions() {
    for n in [4, 5, 6, 7] {
        let policy = load(&encode_weights(&random_policy(&[n, 64, 64, 64, 7], WeightType::Int8, 21)));
        let mut run = ClosedLoopRun::with_defaults(RoadClass::D, 20.0, 5).unwrap();
        let mut c = PolicyController::new(&policy);
        let mut lines = vec![format!("time_s,{},action", OBSERVATION_COLUMNS.join(","))];
        let mut levels = Vec::new();
        let s = run_policy(&mut c, &mut run, 1_000, |st| {
            let m = &st.measurement;
            lines.push(format!(
                "{:.16e},{:.16e},{:.16e},{:.16e},{:.16e},{:.16e},{:.16e},{:.16e},{}",
                st.time_s,
                m.body_acc_mps2,
                m.body_vel_mps,
                m.wheel_vel_mps,
                m.deflection_m,
                st.previous_current_a,
                m.wheel_acc_mps2,
                m.coil_current_a,
                st.decision.level
            ));
            levels.push(st.decision.level);
            Ok::<(), ()>(())
        })
        .unwrap();
        assert_eq!(levels.len() as u64, s.decisions);
        // The policy does not pick one level throughout (the test would prove little otherwise).
        assert!(levels.iter().any(|&l| l != levels[0]), "{n} inputs");
        let cols = LogColumns::parse_header(&lines[0]).unwrap();
        assert_eq!(cols.observation_count(), 7);
        let mut replay = PolicyController::new(&policy);
        for (line, &level) in lines[1..].iter().zip(&levels) {
            let row = cols.parse_row(line).unwrap();
            assert_eq!(row.action, Some(level as u32));
            assert_eq!(replay.decide(&row.raw[..n]).level, level, "{n} inputs");
        }
    }
}
