//! The Rust env reproduces `tests/data/golden_env.csv` (written through the Python bindings)
//! to the bit: the cross-language regression of the environment.

use mrd_core::damper::MrDamperParams;
use mrd_core::env::{EnvParams, ObservationKind, QuarterCarEnv, RewardForm, RewardParams, RewardScaling, RoadClassSet};
use mrd_core::road::RoadClass;

const GOLDEN: &str = include_str!("../../../tests/data/golden_env.csv");

fn header_value(key: &str) -> &'static str {
    let line = GOLDEN.lines().next().expect("header line");
    line.split([' ', ';'])
        .find_map(|kv| kv.strip_prefix(key).and_then(|rest| rest.strip_prefix('=')))
        .unwrap_or_else(|| panic!("golden header has no {key}"))
}

#[test]
fn env_reproduces_golden_trajectory() {
    let seed: u64 = header_value("seed").parse().unwrap();
    let index: u64 = header_value("index").parse().unwrap();
    let classes: Vec<RoadClass> =
        header_value("road_classes").chars().map(|c| RoadClass::from_letter(c).unwrap()).collect();
    let params = EnvParams {
        episode_steps: header_value("episode_steps").parse().unwrap(),
        warmup_steps: header_value("warmup_steps").parse().unwrap(),
        randomization: header_value("randomization").parse().unwrap(),
        road_classes: RoadClassSet::new(&classes).unwrap(),
        reward: RewardParams {
            deflection_scale_m: header_value("deflection_scale_m").parse().unwrap(),
            tire_load_scale_n: header_value("tire_load_scale_n").parse().unwrap(),
            form: RewardForm::Absolute,
            scaling: RewardScaling::Fixed,
            ..RewardParams::default()
        },
        observation: ObservationKind::Paper,
        ..EnvParams::default_for(MrDamperParams::default()).unwrap()
    };
    let mut env = QuarterCarEnv::new(params, seed, index).unwrap();
    env.reset(Some(seed)).unwrap();
    let mut rows = 0;
    for line in GOLDEN.lines().skip(2) {
        let cells: Vec<&str> = line.split(',').collect();
        let k: usize = cells[0].parse().unwrap();
        let action: usize = cells[1].parse().unwrap();
        assert_eq!(action, (k * 5 + 3) % 7, "action sequence of row {k}");
        let f = |i: usize| -> f64 { cells[i].parse().unwrap() };
        let r = env.step(action).unwrap();
        for (j, o) in r.observation.iter().take(4).enumerate() {
            assert_eq!((*o as f64).to_bits(), f(2 + j).to_bits(), "row {k} obs{j}");
        }
        assert_eq!(r.reward.to_bits(), f(6).to_bits(), "row {k} reward");
        for (j, t) in r.terms.iter().enumerate() {
            assert_eq!(t.to_bits(), f(7 + j).to_bits(), "row {k} term{j}");
        }
        assert_eq!(r.truncated, cells[11] == "1", "row {k} truncated");
        assert_eq!(r.current_a.to_bits(), f(12).to_bits(), "row {k} current");
        if r.truncated {
            env.reset(None).unwrap();
        }
        rows += 1;
    }
    assert_eq!(rows, 500);
}
