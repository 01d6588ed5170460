//! The forward pass against straightforward references, and the fail-safe decision.

use mrd_core::control::{Controller, Measurement};
use mrd_core::env::{observe, ObservationKind, MAX_OBSERVATION_SIZE, OBSERVATION_LIMIT, OBSERVATION_SCALE};
use policy_runner::controller::{argmax, check_and_scale, raw_observation};
use policy_runner::encode::{constant_policy, encode_weights, random_policy, LayerWeights, PolicySpec, SplitMix64};
use policy_runner::weights::{Activation, WeightType};
use policy_runner::{FallbackReason, Policy, PolicyController, Scratch};

fn load(spec: &PolicySpec) -> Box<Policy> {
    let mut p = Box::new(Policy::new());
    p.load(&encode_weights(spec)).unwrap();
    p
}

/// The spec's arithmetic, written the obvious way: row-major weights, one f32 multiply and one
/// f32 add per term in increasing input order from 0.0, then scale, then bias, then activation.
fn reference_f32(spec: &PolicySpec, x: &[f32]) -> Vec<f32> {
    let mut v = x.to_vec();
    for layer in &spec.layers {
        let (n_in, n_out) = (usize::from(layer.n_in), usize::from(layer.n_out));
        let mut y = vec![0.0f32; n_out];
        for (o, yo) in y.iter_mut().enumerate() {
            let mut acc = 0.0f32;
            for i in 0..n_in {
                let w = match &layer.weights {
                    LayerWeights::F32(w) => w[o * n_in + i],
                    LayerWeights::Int8 { q, .. } => f32::from(q[o * n_in + i]),
                    LayerWeights::Int16 { q, .. } => f32::from(q[o * n_in + i]),
                };
                acc += w * v[i];
            }
            let t = match &layer.weights {
                LayerWeights::F32(_) => acc,
                LayerWeights::Int8 { scales, .. } | LayerWeights::Int16 { scales, .. } => scales[o] * acc,
            };
            let r = layer.bias[o] + t;
            *yo = if layer.activation == Activation::Relu && r < 0.0 { 0.0 } else { r };
        }
        v = y;
    }
    v
}

/// Loose reference: dequantised weights, f64 accumulation.
fn reference_f64(spec: &PolicySpec, x: &[f32]) -> Vec<f64> {
    let mut v: Vec<f64> = x.iter().map(|&a| f64::from(a)).collect();
    for layer in &spec.layers {
        let (n_in, n_out) = (usize::from(layer.n_in), usize::from(layer.n_out));
        let w = layer.weights.dequantised(n_in);
        v = (0..n_out)
            .map(|o| {
                let r = f64::from(layer.bias[o]) + (0..n_in).map(|i| f64::from(w[o * n_in + i]) * v[i]).sum::<f64>();
                if layer.activation == Activation::Relu {
                    r.max(0.0)
                } else {
                    r
                }
            })
            .collect();
    }
    v
}

const SHAPES: [&[usize]; 7] = [
    &[4, 64, 64, 64, 7],
    &[4, 8, 7],
    &[1, 1],
    &[3, 17, 33, 2],
    &[16, 128, 100, 16],
    &[4, 31, 32, 33, 5],
    &[2, 128, 128, 128, 128, 128, 128, 128, 3],
];

#[test]
fn forward_equals_the_same_order_f32_reference_to_the_bit() {
    let mut rng = SplitMix64::new(11);
    let mut scratch = Scratch::new();
    for (k, sizes) in SHAPES.iter().enumerate() {
        for t in [WeightType::F32, WeightType::Int8, WeightType::Int16] {
            let spec = random_policy(sizes, t, 100 + k as u64);
            let p = load(&spec);
            for _ in 0..50 {
                let x: Vec<f32> = (0..sizes[0]).map(|_| rng.uniform(-3.0, 3.0) as f32).collect();
                let got = p.forward(&x, &mut scratch).unwrap().to_vec();
                let want = reference_f32(&spec, &x);
                let got_bits: Vec<u32> = got.iter().map(|v| v.to_bits()).collect();
                let want_bits: Vec<u32> = want.iter().map(|v| v.to_bits()).collect();
                assert_eq!(got_bits, want_bits, "{sizes:?} {t:?}");
            }
        }
    }
}

#[test]
fn forward_is_close_to_an_f64_reference() {
    let mut rng = SplitMix64::new(12);
    let mut scratch = Scratch::new();
    for sizes in SHAPES {
        for t in [WeightType::F32, WeightType::Int8, WeightType::Int16] {
            let spec = random_policy(sizes, t, 7);
            let p = load(&spec);
            for _ in 0..20 {
                let x: Vec<f32> = (0..sizes[0]).map(|_| rng.uniform(-3.0, 3.0) as f32).collect();
                let got = p.forward(&x, &mut scratch).unwrap();
                let want = reference_f64(&spec, &x);
                let norm = want.iter().fold(1.0f64, |m, v| m.max(v.abs()));
                for (g, w) in got.iter().zip(&want) {
                    assert!((f64::from(*g) - w).abs() <= 1e-4 * norm, "{sizes:?} {t:?}: {g} vs {w}");
                }
            }
        }
    }
}

#[test]
fn quantised_models_track_the_f32_model() {
    // Same float weights, quantised as `mrd export` does: decisions agree on most inputs.
    let f = random_policy(&[4, 64, 64, 64, 7], WeightType::F32, 5);
    let q = random_policy(&[4, 64, 64, 64, 7], WeightType::Int16, 5);
    let (pf, pq) = (load(&f), load(&q));
    let (mut cf, mut cq) = (PolicyController::new(&pf), PolicyController::new(&pq));
    let mut rng = SplitMix64::new(3);
    let mut agree = 0;
    for _ in 0..1000 {
        let raw: Vec<f64> = OBSERVATION_SCALE.iter().map(|s| rng.uniform(-2.0, 2.0) * s).collect();
        agree += usize::from(cf.decide(&raw).level == cq.decide(&raw).level);
    }
    assert!(agree >= 990, "{agree} / 1000");
}

#[test]
fn scaling_is_exactly_the_envs_observe() {
    for kind in ObservationKind::ALL {
        let n = kind.len();
        let p = load(&random_policy(&[n, 8, 7], WeightType::F32, 1));
        assert_eq!(p.obs_scale(), &OBSERVATION_SCALE[..n]);
        let mut rng = SplitMix64::new(5);
        for _ in 0..10_000 {
            let m = Measurement {
                body_acc_mps2: rng.uniform(-20.0, 20.0),
                body_vel_mps: rng.uniform(-1.0, 1.0),
                wheel_vel_mps: rng.uniform(-3.0, 3.0),
                deflection_m: rng.uniform(-0.1, 0.1),
                wheel_acc_mps2: rng.uniform(-80.0, 80.0),
                coil_current_a: rng.uniform(0.0, 3.0),
            };
            let previous_current_a = rng.uniform(0.0, 3.0);
            let raw = raw_observation(&m, previous_current_a);
            let mut x = [0.0f32; MAX_OBSERVATION_SIZE];
            check_and_scale(&raw[..n], p.obs_scale(), p.obs_limit(), &mut x[..n]).unwrap();
            let want = observe(&m, previous_current_a);
            assert_eq!(
                x[..n].iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
                want[..n].iter().map(|v| v.to_bits()).collect::<Vec<_>>()
            );
        }
    }
}

#[test]
fn argmax_takes_the_first_largest() {
    assert_eq!(argmax(&[1.0, 3.0, 3.0, 2.0]), Ok(1));
    assert_eq!(argmax(&[-1.0, -1.0]), Ok(0));
    assert_eq!(argmax(&[0.0, -0.0]), Ok(0));
    assert_eq!(argmax(&[-0.0, 0.0]), Ok(0));
    assert_eq!(argmax(&[f32::MIN, f32::MAX]), Ok(1));
    assert_eq!(argmax(&[1.0, f32::NAN]), Err(FallbackReason::NonFiniteLogit { level: 1 }));
    assert_eq!(argmax(&[f32::INFINITY]), Err(FallbackReason::NonFiniteLogit { level: 0 }));
    // A tie in a real model: two equal biases, zero weights.
    let mut spec = constant_policy(&[4, 8, 7], 5);
    spec.layers[1].bias[2] = 1.0;
    let p = load(&spec);
    assert_eq!(PolicyController::new(&p).decide(&[0.0; 4]).level, 2);
}

#[test]
fn fail_safe_takes_the_fallback_level_and_counts() {
    let mut spec = constant_policy(&[4, 8, 7], 3);
    spec.header.fallback_level = 1;
    spec.header.obs_limit = vec![10.0, 1.0, 2.0, 0.05];
    let p = load(&spec);
    let mut c = PolicyController::new(&p);
    let ok = c.decide(&[10.0, -1.0, 2.0, -0.05]);
    assert_eq!((ok.level, ok.current_a, ok.fallback), (3, 1.5, None));
    let cases: [([f64; 4], FallbackReason); 6] = [
        ([f64::NAN, 0.0, 0.0, 0.0], FallbackReason::NonFinite { input: 0 }),
        ([0.0, f64::INFINITY, 0.0, 0.0], FallbackReason::NonFinite { input: 1 }),
        ([0.0, 0.0, f64::NEG_INFINITY, 0.0], FallbackReason::NonFinite { input: 2 }),
        ([0.0, 0.0, 0.0, 0.050_000_000_000_000_01], FallbackReason::OutOfRange { input: 3 }),
        ([-10.5, 0.0, 0.0, 0.0], FallbackReason::OutOfRange { input: 0 }),
        ([0.0, 0.0, 2.000_000_000_000_001, f64::NAN], FallbackReason::OutOfRange { input: 2 }),
    ];
    for (raw, reason) in cases {
        let d = c.decide(&raw);
        assert_eq!((d.level, d.current_a, d.fallback), (1, 0.5, Some(reason)), "{raw:?}");
        assert!(d.is_fallback());
    }
    let d = c.decide(&[0.0; 3]);
    assert_eq!(d.fallback, Some(FallbackReason::InputCount { given: 3 }));
    assert_eq!(d.level, 1);
    assert_eq!((c.decisions(), c.fallbacks()), (8, 7));
    // Valid again afterwards.
    assert_eq!(c.decide(&[0.0; 4]).level, 3);
}

#[test]
fn overflow_inside_the_network_falls_back() {
    let mut spec = constant_policy(&[1, 2, 2], 0);
    spec.header.obs_scale = vec![1.0];
    spec.header.obs_limit = vec![f64::MAX];
    spec.header.fallback_level = 1;
    spec.layers[0].weights = LayerWeights::F32(vec![3e38, -3e38]);
    spec.layers[1].weights = LayerWeights::F32(vec![1e38, 1e38, 1.0, 1.0]);
    let p = load(&spec);
    let mut c = PolicyController::new(&p);
    let d = c.decide(&[1e30]);
    assert!(matches!(d.fallback, Some(FallbackReason::NonFiniteLogit { .. })), "{d:?}");
    assert_eq!(d.level, 1);
    // A huge raw value that scales to f32 infinity is caught the same way.
    let d = c.decide(&[1e300]);
    assert_eq!(d.level, 1);
    assert!(d.is_fallback());
}

#[test]
fn empty_storage_never_panics() {
    let p = Box::new(Policy::new());
    let mut c = PolicyController::new(&p);
    let d = c.decide(&[0.0; 4]);
    assert_eq!((d.level, d.current_a, d.fallback), (0, 0.0, Some(FallbackReason::NoPolicy)));
    assert!(p.forward(&[0.0; 4], &mut Scratch::new()).is_none());
}

#[test]
fn the_controller_is_an_mrd_core_controller() {
    let p = load(&constant_policy(&[4, 8, 7], 4));
    let mut c = PolicyController::new(&p);
    assert_eq!(Controller::current_a(&mut c, &Measurement::default()), 2.0);
    let bad = Measurement { body_acc_mps2: f64::from(OBSERVATION_LIMIT) * 1e3, ..Default::default() };
    assert_eq!(Controller::current_a(&mut c, &bad), 0.0);
}
