//! The integer-only format v2: the parser's refusals (each names the field, layer and offset),
//! the requantisation against exact rational arithmetic, the input quantiser's edges, and the
//! memory the in-place policy needs.

use policy_runner::encode::{encode_weights, fix_crc, random_policy};
use policy_runner::int_kernels::{Kernel, WeightLayout};
use policy_runner::int_policy::{
    quantize_input, requantize, IntController, IntPolicy, INT_FORMAT_VERSION, INVALID_INPUT_Q, MAX_INPUT_Q,
};
use policy_runner::quantize::{
    encode_int_weights, encode_int_weights_in, quantize_multiplier, quantize_policy, IntPolicySpec,
};
use policy_runner::weights::{Field, WeightType, WeightsErrorKind};
use policy_runner::{FallbackReason, Policy};

fn spec(sizes: &[usize]) -> IntPolicySpec {
    let mut p = Box::new(Policy::new());
    p.load(&encode_weights(&random_policy(sizes, WeightType::F32, 3))).unwrap();
    let calibration: Vec<Vec<f64>> =
        (0..500).map(|k| p.obs_scale().iter().map(|s| s * ((k % 41) as f64 / 10.0 - 2.0)).collect()).collect();
    quantize_policy(&p, &calibration).unwrap()
}

#[test]
fn a_valid_file_parses_and_the_old_version_is_refused_by_it_with_a_clear_error() {
    let bytes = encode_int_weights(&spec(&[4, 64, 64, 64, 7]));
    let p = IntPolicy::parse(&bytes).unwrap();
    assert_eq!((p.n_inputs(), p.n_layers(), p.n_levels()), (4, 4, 7));
    let v1 = encode_weights(&random_policy(&[4, 8, 7], WeightType::Int8, 1));
    let e = IntPolicy::parse(&v1).unwrap_err();
    assert_eq!((e.field, e.offset, e.kind), (Field::Version, 8, WeightsErrorKind::UnsupportedVersion { found: 1 }));
    // A v1 reader refuses v2 and names the reader that takes it.
    let e = Policy::new().load(&bytes).unwrap_err();
    assert!(e.to_string().contains("IntPolicy"), "{e}");
    assert_eq!(INT_FORMAT_VERSION, 2);
}

#[test]
fn refusals_name_the_field_layer_and_offset() {
    let good = spec(&[4, 16, 7]);
    let check = |s: &IntPolicySpec, field: Field, layer: Option<usize>| {
        let e = IntPolicy::parse(&encode_int_weights(s)).unwrap_err();
        assert_eq!((e.field, e.layer), (field, layer), "{e}");
        assert!(e.to_string().contains(field.name()), "{e}");
    };
    let mut s = good.clone();
    s.layers[1].weights[3] = i8::MIN;
    check(&s, Field::Weights, Some(1));
    let mut s = good.clone();
    s.layers[0].shift[2] = 0;
    check(&s, Field::Shift, Some(0));
    let mut s = good.clone();
    s.layers[0].shift[2] = 63;
    check(&s, Field::Shift, Some(0));
    let mut s = good.clone();
    s.layers[1].multiplier[0] = -1;
    check(&s, Field::Multiplier, Some(1));
    let mut s = good.clone();
    s.layers[0].bias[0] = (1 << 30) + 1;
    check(&s, Field::Bias, Some(0));
    let mut s = good.clone();
    s.layers[1].output_scale = f32::NAN;
    check(&s, Field::OutputScale, Some(1));
    let mut s = good.clone();
    s.obs_quant_mult[1] = 0.0;
    check(&s, Field::ObsQuantMult, None);
    let mut s = good.clone();
    s.input_scale[0] = -1.0;
    check(&s, Field::InputScale, None);
    let mut s = good.clone();
    s.layers[1].relu = true;
    check(&s, Field::Activation, Some(1));
    // A flipped weight byte is a checksum mismatch; a weight type other than 3 or 4 is refused.
    let mut bytes = encode_int_weights(&good);
    let n = bytes.len();
    bytes[n - 40] ^= 0x10;
    let e = IntPolicy::parse(&bytes).unwrap_err();
    assert!(matches!(e.kind, WeightsErrorKind::ChecksumMismatch { .. }), "{e}");
    let mut bytes = encode_int_weights(&good);
    let wt = 28 + 8 * (4 + 4 + 7) + 8 * 4 + 5;
    bytes[wt] = 1;
    fix_crc(&mut bytes);
    let e = IntPolicy::parse(&bytes).unwrap_err();
    assert_eq!((e.field, e.layer, e.offset), (Field::WeightType, Some(0), wt));
    // Truncation anywhere is refused, never a panic.
    let bytes = encode_int_weights(&good);
    for cut in 0..bytes.len() {
        assert!(IntPolicy::parse(&bytes[..cut]).is_err());
    }
}

#[test]
fn requantize_is_the_exact_rounded_quotient() {
    let mut state = 0x1234_5678_9ABC_DEF0u64;
    let mut next = || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        state
    };
    for _ in 0..200_000 {
        let acc = (next() as i32) >> (next() % 8);
        let m = ((next() >> 33) as i32).max(0);
        let sh = (1 + next() % 62) as u8;
        let p = i128::from(acc) * i128::from(m);
        let d = 1i128 << sh;
        let r = (p.abs() + d / 2) / d;
        let want = (if p < 0 { -r } else { r }).clamp(i128::from(i32::MIN), i128::from(i32::MAX)) as i32;
        assert_eq!(requantize(acc, m, sh), want, "{acc} {m} {sh}");
    }
    for real in [1e-9, 1e-5, 0.003, 0.5, 0.999_999, 1.0, 3.7, 1e6] {
        let (m, sh) = quantize_multiplier(real);
        let back = f64::from(m) / 2f64.powi(i32::from(sh));
        assert!(((back - real) / real).abs() < 1e-9, "{real}: {m} / 2^{sh}");
        assert!(m >= 1 << 30, "{real}: m {m} is not normalised");
    }
    assert_eq!(quantize_multiplier(0.0), (0, 1));
    // Below 2^30 / 2^62 the multiplier cannot be normalised: the largest shift, a small m.
    assert_eq!(quantize_multiplier(1e-12), (4_611_686, 62));
}

#[test]
fn input_quantiser_edges() {
    let q = |raw: f64| quantize_input(raw, 10.0, 100.0, 2);
    assert_eq!(q(0.0), Ok(0));
    assert_eq!(q(0.005), Ok(1)); // 0.5 rounds away from zero
    assert_eq!(q(-0.005), Ok(-1));
    assert_eq!(q(0.0049), Ok(0));
    assert_eq!(q(10.0), Ok(1000));
    assert_eq!(quantize_input(10.0, 10.0, 1e6, 0), Ok(MAX_INPUT_Q)); // saturates
    assert_eq!(quantize_input(-10.0, 10.0, 1e6, 0), Ok(-MAX_INPUT_Q));
    assert_eq!(q(10.000_001), Err(FallbackReason::OutOfRange { input: 2 }));
    assert_eq!(q(f64::NAN), Err(FallbackReason::NonFinite { input: 2 }));
    assert_eq!(q(f64::NEG_INFINITY), Err(FallbackReason::NonFinite { input: 2 }));
    assert_eq!(q(1e300), Err(FallbackReason::OutOfRange { input: 2 }));

    let bytes = encode_int_weights(&spec(&[4, 16, 7]));
    let p = IntPolicy::parse(&bytes).unwrap();
    let mut c = IntController::new(&p);
    let d = c.decide_quantized(&[0, INVALID_INPUT_Q, 0, 0]);
    assert_eq!((d.level, d.fallback), (p.fallback_level(), Some(FallbackReason::InvalidQuantized { input: 1 })));
    let d = c.decide(&[0.0, 0.0, f64::NAN, 0.0]);
    assert_eq!(d.fallback, Some(FallbackReason::NonFinite { input: 2 }));
    let d = c.decide(&[0.0, 0.0]);
    assert_eq!(d.fallback, Some(FallbackReason::InputCount { given: 2 }));
    assert_eq!((c.decisions(), c.fallbacks()), (3, 3));
}

#[test]
fn the_in_place_policy_and_its_controller_fit_in_4_kb() {
    // RAM beyond the file's bytes (which it borrows): the tables and the scratch.
    let ram = std::mem::size_of::<IntPolicy<'_>>() + std::mem::size_of::<IntController<'_, '_>>();
    assert!(ram <= 4096, "{ram} bytes");
}

/// Every kernel on every layout gives the same logits, to the bit, on the paper's network and
/// on odd shapes (padding in every direction), and the row-major files of the first v2 version
/// decide as their blocked re-encoding does.
#[test]
fn kernels_and_layouts_give_identical_logits() {
    for sizes in [&[4usize, 64, 64, 64, 7][..], &[6, 64, 64, 64, 7], &[5, 13, 3], &[16, 128, 128, 16]] {
        let s = spec(sizes);
        let blocked = encode_int_weights(&s);
        let rows = encode_int_weights_in(&s, WeightLayout::RowMajor);
        assert_ne!(blocked, rows);
        let mut policies: Vec<IntPolicy<'_>> = Vec::new();
        for bytes in [&blocked, &rows] {
            for kernel in [Kernel::Portable, Kernel::Avx2, Kernel::AvxVnni] {
                let mut p = IntPolicy::parse(bytes).unwrap();
                p.set_kernel(kernel);
                policies.push(p);
            }
        }
        let n = sizes[0];
        let mut state = 11u64;
        let mut scratch: Vec<_> = policies.iter().map(|_| policy_runner::int_policy::IntScratch::new()).collect();
        for _ in 0..2000 {
            let x: Vec<i16> = (0..n)
                .map(|_| {
                    state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                    (((state >> 33) % 65_535) as i32 - i32::from(MAX_INPUT_Q)) as i16
                    // -32767..=32767
                })
                .collect();
            let reference = policies[0].forward(&x, &mut scratch[0]).unwrap().to_vec();
            for (k, (p, sc)) in policies.iter().zip(scratch.iter_mut()).enumerate().skip(1) {
                assert_eq!(p.forward(&x, sc).unwrap(), &reference[..], "{sizes:?} policy {k} ({:?})", p.kernel());
            }
        }
    }
}

#[test]
fn a_blocked_file_with_non_zero_padding_is_refused_at_the_padding_byte() {
    let s = spec(&[6, 13, 7]); // 6 inputs pad to 8, 13 outputs to 16
    let mut bytes = encode_int_weights(&s);
    let p = IntPolicy::parse(&bytes).unwrap();
    assert_eq!(p.layers()[0].layout, WeightLayout::Blocked);
    // Layer 0's first padding byte: output 0, input 6 (group 1, lane 0, k 2).
    let at = 28 + 8 * (6 + 6 + 7) + 4 * 6 + 4 * 6 + 10 + policy_runner::int_kernels::blocked_index(6, 0, 6);
    assert_eq!(bytes[at], 0);
    bytes[at] = 5;
    fix_crc(&mut bytes);
    let e = IntPolicy::parse(&bytes).unwrap_err();
    assert_eq!((e.field, e.layer, e.offset), (Field::Weights, Some(0), at), "{e}");
    assert!(matches!(e.kind, WeightsErrorKind::NonZeroPadding { value: 5 }), "{e}");
}
