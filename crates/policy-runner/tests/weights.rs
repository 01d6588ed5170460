//! The weights file: round trips and every refusal of docs/weights-format.md, each naming the
//! field, the layer and the byte offset.

use policy_runner::encode::{
    constant_policy, encode_weights, fix_crc, random_policy, LayerWeights, PolicySpec, DEFAULT_CONTROL_PERIOD_S,
};
use policy_runner::weights::{
    Activation, Field, WeightType, CONTROL_PERIOD_OFFSET, HEADER_BYTES, LAYER_HEADER_BYTES, MAX_INPUTS, MAX_LAYERS,
    MAX_LEVELS, MAX_WIDTH,
};
use policy_runner::{Policy, WeightsError, WeightsErrorKind};

fn load(bytes: &[u8]) -> Result<Box<Policy>, WeightsError> {
    let mut p = Box::new(Policy::new());
    p.load(bytes).map(|()| p)
}

fn err(bytes: &[u8]) -> WeightsError {
    match load(bytes) {
        Ok(_) => panic!("accepted an invalid file"),
        Err(e) => e,
    }
}

fn spec() -> PolicySpec {
    random_policy(&[4, 8, 7], WeightType::F32, 1)
}

/// Offset of layer `l`'s record in a file of `spec`.
fn layer_offset(spec: &PolicySpec, l: usize) -> usize {
    let mut off = HEADER_BYTES + 16 * spec.header.obs_scale.len() + 8 * spec.header.levels_a.len();
    for layer in &spec.layers[..l] {
        let (n_in, n_out) = (usize::from(layer.n_in), usize::from(layer.n_out));
        let t = layer.weights.weight_type();
        off += LAYER_HEADER_BYTES + if t.is_quantised() { 4 * n_out } else { 0 } + n_in * n_out * t.bytes() + 4 * n_out;
    }
    off
}

#[test]
fn round_trip_every_type_and_shape() {
    for (k, (sizes, t)) in [
        (&[4usize, 64, 64, 64, 7][..], WeightType::F32),
        (&[4, 64, 64, 64, 7], WeightType::Int8),
        (&[4, 64, 64, 64, 7], WeightType::Int16),
        (&[1, 1], WeightType::F32),
        (&[16, 128, 16], WeightType::Int8),
        (&[3, 17, 33, 2], WeightType::Int16),
    ]
    .into_iter()
    .enumerate()
    {
        let s = random_policy(sizes, t, k as u64);
        let bytes = encode_weights(&s);
        let p = load(&bytes).unwrap();
        assert!(p.is_loaded());
        assert_eq!(p.n_inputs(), sizes[0]);
        assert_eq!(p.n_levels(), *sizes.last().unwrap());
        assert_eq!(p.n_layers(), sizes.len() - 1);
        assert_eq!(p.obs_scale(), &s.header.obs_scale[..]);
        assert_eq!(p.obs_limit(), &s.header.obs_limit[..]);
        assert_eq!(p.levels_a(), &s.header.levels_a[..]);
        assert_eq!(p.fallback_level(), 0);
        assert_eq!(p.control_period_s().to_bits(), DEFAULT_CONTROL_PERIOD_S.to_bits());
        assert_eq!(p.file_len(), bytes.len());
        for (l, info) in p.layers().iter().enumerate() {
            assert_eq!((info.n_in, info.n_out), (sizes[l], sizes[l + 1]));
            assert_eq!(info.weight_type, t);
            let want = if l + 2 == sizes.len() { Activation::None } else { Activation::Relu };
            assert_eq!(info.activation, want);
        }
        let crc = u32::from_le_bytes(bytes[bytes.len() - 4..].try_into().unwrap());
        assert_eq!(p.crc32(), crc);
    }
}

#[test]
fn the_largest_model_the_limits_allow_fits() {
    let mut sizes = vec![MAX_INPUTS];
    sizes.extend([MAX_WIDTH; MAX_LAYERS - 1]);
    sizes.push(MAX_LEVELS);
    let p = load(&encode_weights(&random_policy(&sizes, WeightType::F32, 3))).unwrap();
    assert_eq!(p.n_layers(), MAX_LAYERS);
    // Every layer wide, the first and the last at their own limits.
    let mut sizes = vec![MAX_INPUTS, MAX_WIDTH, MAX_LEVELS];
    sizes.insert(1, MAX_WIDTH);
    assert!(load(&encode_weights(&random_policy(&sizes, WeightType::Int16, 3))).is_ok());
}

#[test]
fn wrong_magic_version_and_byte_order() {
    let good = encode_weights(&spec());
    let mut b = good.clone();
    b[0] = b'X';
    let e = err(&b);
    assert_eq!((e.field, e.offset, e.kind), (Field::Magic, 0, WeightsErrorKind::BadMagic));
    assert_eq!(err(b"GARBAGE").kind, WeightsErrorKind::BadMagic);
    assert_eq!(err(b"").kind, WeightsErrorKind::Truncated { file_len: 0 });

    let mut b = good.clone();
    b[8..10].copy_from_slice(&2u16.to_le_bytes());
    fix_crc(&mut b);
    let e = err(&b);
    assert_eq!((e.field, e.offset, e.kind), (Field::Version, 8, WeightsErrorKind::UnsupportedVersion { found: 2 }));
    assert!(e.to_string().contains("version 2 is not supported"), "{e}");

    let mut b = good.clone();
    b[10..12].copy_from_slice(&[0xFE, 0xFF]);
    fix_crc(&mut b);
    let e = err(&b);
    assert_eq!((e.field, e.offset, e.kind), (Field::ByteOrder, 10, WeightsErrorKind::BigEndian));
    assert!(e.to_string().contains("big-endian"), "{e}");

    // A whole big-endian header (version 1 as 00 01) is still reported as big-endian.
    let mut b = good.clone();
    b[8..12].copy_from_slice(&[0x00, 0x01, 0xFE, 0xFF]);
    assert_eq!(err(&b).kind, WeightsErrorKind::BigEndian);

    let mut b = good;
    b[10..12].copy_from_slice(&[0x12, 0x34]);
    fix_crc(&mut b);
    assert_eq!(err(&b).kind, WeightsErrorKind::BadByteOrder { found: 0x3412 });
}

#[test]
fn every_truncation_is_refused() {
    for s in [spec(), random_policy(&[4, 16, 7], WeightType::Int8, 2), random_policy(&[2, 3, 2], WeightType::Int16, 3)]
    {
        let bytes = encode_weights(&s);
        let mut p = Box::new(Policy::new());
        for n in 0..bytes.len() {
            let e = p.load(&bytes[..n]).expect_err("a truncated file was accepted");
            assert!(!p.is_loaded());
            if n >= 8 {
                assert!(matches!(e.kind, WeightsErrorKind::Truncated { file_len } if file_len == n), "{n}: {e}");
                assert!(e.offset <= n, "{n}: {e}");
            }
        }
        p.load(&bytes).unwrap();
    }
}

#[test]
fn truncation_names_the_field_and_element() {
    let s = spec();
    let bytes = encode_weights(&s);
    // Cut inside obs_limit[1].
    let cut = HEADER_BYTES + 4 * 8 + 8 + 3;
    let e = err(&bytes[..cut]);
    assert_eq!((e.field, e.index, e.offset), (Field::ObsLimit, Some(1), HEADER_BYTES + 40));
    // Cut inside the weights of layer 1.
    let l1 = layer_offset(&s, 1);
    let e = err(&bytes[..l1 + LAYER_HEADER_BYTES + 4 * 5 + 1]);
    assert_eq!((e.field, e.layer, e.index), (Field::Weights, Some(1), Some(5)));
    assert!(e.to_string().starts_with("weights[5] of layer 1 at byte"), "{e}");
    // Cut inside the checksum.
    let e = err(&bytes[..bytes.len() - 1]);
    assert_eq!((e.field, e.offset), (Field::Crc32, bytes.len() - 4));
}

#[test]
fn trailing_bytes() {
    let mut b = encode_weights(&spec());
    let n = b.len();
    b.extend_from_slice(&[0, 0]);
    let e = err(&b);
    assert_eq!((e.field, e.offset, e.kind), (Field::Crc32, n, WeightsErrorKind::TrailingBytes { extra: 2 }));
}

#[test]
fn counts_out_of_range() {
    let good = encode_weights(&spec());
    for (offset, field, value, max) in [
        (12, Field::NInputs, 0u16, 16u32),
        (12, Field::NInputs, 17, 16),
        (14, Field::NLayers, 0, 8),
        (14, Field::NLayers, 9, 8),
        (16, Field::NLevels, 0, 16),
        (16, Field::NLevels, 17, 16),
    ] {
        let mut b = good.clone();
        b[offset..offset + 2].copy_from_slice(&value.to_le_bytes());
        fix_crc(&mut b);
        let e = err(&b);
        assert_eq!((e.field, e.offset), (field, offset));
        assert_eq!(e.kind, WeightsErrorKind::CountOutOfRange { value: u32::from(value), min: 1, max });
    }
    let mut s = spec();
    s.layers[0].n_out = 129;
    let e = err(&encode_weights(&s));
    assert_eq!((e.field, e.layer, e.offset), (Field::NOut, Some(0), layer_offset(&s, 0) + 2));
    assert_eq!(e.kind, WeightsErrorKind::CountOutOfRange { value: 129, min: 1, max: 128 });
}

#[test]
fn layers_must_chain_and_end_in_the_levels() {
    let mut s = random_policy(&[4, 8, 6, 7], WeightType::F32, 4);
    s.layers[1].n_in = 9;
    let e = err(&encode_weights(&s));
    assert_eq!((e.field, e.layer, e.offset), (Field::NIn, Some(1), layer_offset(&s, 1)));
    assert_eq!(e.kind, WeightsErrorKind::DoesNotChain { value: 9, expected: 8 });
    assert!(e.to_string().contains("of layer 1"), "{e}");

    let mut s = spec();
    s.layers[0].n_in = 3;
    assert_eq!(err(&encode_weights(&s)).kind, WeightsErrorKind::DoesNotChain { value: 3, expected: 4 });

    // Last layer's outputs differ from n_levels.
    let mut s = spec();
    s.header.levels_a.push(3.5);
    let e = err(&encode_weights(&s));
    assert_eq!((e.field, e.layer), (Field::NOut, Some(1)));
    assert_eq!(e.kind, WeightsErrorKind::LastLayerMismatch { value: 7, n_levels: 8 });

    // Last layer with an activation.
    let mut s = spec();
    s.layers[1].activation = Activation::Relu;
    let e = err(&encode_weights(&s));
    assert_eq!(
        (e.field, e.layer, e.kind),
        (Field::Activation, Some(1), WeightsErrorKind::LastLayerActivation { value: 1 })
    );
}

#[test]
fn unknown_codes() {
    let s = spec();
    let good = encode_weights(&s);
    let l0 = layer_offset(&s, 0);
    for (delta, field) in [(4, Field::Activation), (5, Field::WeightType)] {
        let mut b = good.clone();
        b[l0 + delta] = 7;
        fix_crc(&mut b);
        let e = err(&b);
        assert_eq!(
            (e.field, e.layer, e.offset, e.kind),
            (field, Some(0), l0 + delta, WeightsErrorKind::UnknownCode { value: 7 })
        );
    }
}

#[test]
fn non_finite_and_out_of_range_values() {
    let base = spec();
    let obs = HEADER_BYTES;
    let check = |s: &PolicySpec, field: Field, layer: Option<usize>, index: usize, offset: usize| {
        let e = err(&encode_weights(s));
        assert_eq!((e.field, e.layer, e.index, e.offset), (field, layer, Some(index), offset), "{e}");
        e
    };
    let mut s = base.clone();
    s.header.obs_scale[2] = f64::NAN;
    assert!(matches!(check(&s, Field::ObsScale, None, 2, obs + 16).kind, WeightsErrorKind::NonFinite { .. }));
    let mut s = base.clone();
    s.header.obs_scale[0] = 0.0;
    assert_eq!(check(&s, Field::ObsScale, None, 0, obs).kind, WeightsErrorKind::NotPositive { value: 0.0 });
    let mut s = base.clone();
    s.header.obs_limit[3] = f64::INFINITY;
    check(&s, Field::ObsLimit, None, 3, obs + 32 + 24);
    let mut s = base.clone();
    s.header.obs_limit[1] = -1.0;
    assert_eq!(check(&s, Field::ObsLimit, None, 1, obs + 40).kind, WeightsErrorKind::NotPositive { value: -1.0 });
    let mut s = base.clone();
    s.header.levels_a[0] = -0.5;
    assert_eq!(check(&s, Field::LevelsA, None, 0, obs + 64).kind, WeightsErrorKind::Negative { value: -0.5 });
    let mut s = base.clone();
    s.header.levels_a[4] = s.header.levels_a[3];
    let e = check(&s, Field::LevelsA, None, 4, obs + 64 + 32);
    assert!(matches!(e.kind, WeightsErrorKind::NotIncreasing { .. }));
    assert!(e.to_string().contains("strictly increasing"), "{e}");
    let mut s = base.clone();
    s.header.levels_a[6] = f64::NAN;
    check(&s, Field::LevelsA, None, 6, obs + 64 + 48);

    let w_off = |s: &PolicySpec, l: usize| layer_offset(s, l) + LAYER_HEADER_BYTES;
    let mut s = base.clone();
    if let LayerWeights::F32(w) = &mut s.layers[1].weights {
        w[10] = f32::NAN;
    }
    check(&s, Field::Weights, Some(1), 10, w_off(&s, 1) + 40);
    let mut s = base.clone();
    s.layers[0].bias[5] = f32::INFINITY;
    check(&s, Field::Bias, Some(0), 5, w_off(&s, 0) + 4 * 32 + 20);

    let q = random_policy(&[4, 8, 7], WeightType::Int8, 5);
    let mut s = q.clone();
    if let LayerWeights::Int8 { scales, .. } = &mut s.layers[0].weights {
        scales[3] = 0.0;
    }
    assert!(matches!(
        check(&s, Field::Scales, Some(0), 3, w_off(&s, 0) + 12).kind,
        WeightsErrorKind::NotPositive { .. }
    ));
    let mut s = q.clone();
    if let LayerWeights::Int8 { scales, .. } = &mut s.layers[1].weights {
        scales[0] = f32::NAN;
    }
    check(&s, Field::Scales, Some(1), 0, w_off(&s, 1));
    let mut s = q.clone();
    if let LayerWeights::Int8 { q, .. } = &mut s.layers[0].weights {
        q[7] = -128;
    }
    let e = check(&s, Field::Weights, Some(0), 7, w_off(&s, 0) + 32 + 7);
    assert_eq!(e.kind, WeightsErrorKind::QuantOutOfRange { value: -128, limit: 127 });
    let mut s = random_policy(&[4, 8, 7], WeightType::Int16, 6);
    if let LayerWeights::Int16 { q, .. } = &mut s.layers[1].weights {
        q[2] = i16::MIN;
    }
    let e = check(&s, Field::Weights, Some(1), 2, w_off(&s, 1) + 28 + 4);
    assert_eq!(e.kind, WeightsErrorKind::QuantOutOfRange { value: -32768, limit: 32767 });
    // The extremes themselves are fine.
    let mut s = q;
    if let LayerWeights::Int8 { q, .. } = &mut s.layers[0].weights {
        q[0] = -127;
        q[1] = 127;
    }
    assert!(load(&encode_weights(&s)).is_ok());
}

#[test]
fn fallback_level_must_exist() {
    let mut s = spec();
    s.header.fallback_level = 7;
    let e = err(&encode_weights(&s));
    assert_eq!((e.field, e.offset), (Field::FallbackLevel, 18));
    assert_eq!(e.kind, WeightsErrorKind::FallbackOutOfRange { value: 7, n_levels: 7 });
    s.header.fallback_level = 6;
    assert_eq!(load(&encode_weights(&s)).unwrap().fallback_level(), 6);
}

#[test]
fn control_period_is_read_and_validated() {
    assert_eq!((CONTROL_PERIOD_OFFSET, HEADER_BYTES), (20, 28));
    let mut s = spec();
    for period in [1e-9, 0.0005, 0.002, 0.01, 1.0] {
        s.header.control_period_s = period;
        let bytes = encode_weights(&s);
        assert_eq!(bytes[20..28], period.to_le_bytes());
        assert_eq!(load(&bytes).unwrap().control_period_s().to_bits(), period.to_bits());
    }
    for (period, want) in [
        (0.0, WeightsErrorKind::NotPositive { value: 0.0 }),
        (-0.001, WeightsErrorKind::NotPositive { value: -0.001 }),
        (1.0000000000000002, WeightsErrorKind::TooLarge { value: 1.0000000000000002, max: 1.0 }),
        (2.0, WeightsErrorKind::TooLarge { value: 2.0, max: 1.0 }),
    ] {
        s.header.control_period_s = period;
        let e = err(&encode_weights(&s));
        assert_eq!((e.field, e.layer, e.index, e.offset, e.kind), (Field::ControlPeriodS, None, None, 20, want), "{e}");
    }
    for period in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        s.header.control_period_s = period;
        let e = err(&encode_weights(&s));
        assert_eq!((e.field, e.offset), (Field::ControlPeriodS, 20), "{e}");
        assert!(matches!(e.kind, WeightsErrorKind::NonFinite { .. }), "{e}");
    }
    s.header.control_period_s = 0.0;
    let e = err(&encode_weights(&s));
    assert!(e.to_string().starts_with("control_period_s at byte 20: must be > 0"), "{e}");
    s.header.control_period_s = 5.0;
    let e = err(&encode_weights(&s));
    assert!(e.to_string().starts_with("control_period_s at byte 20: must be <= 1, got 5"), "{e}");
    // Truncated inside the period: named, no element index.
    let bytes = encode_weights(&spec());
    let e = err(&bytes[..CONTROL_PERIOD_OFFSET + 3]);
    assert_eq!((e.field, e.index, e.offset), (Field::ControlPeriodS, None, CONTROL_PERIOD_OFFSET));
    assert!(matches!(e.kind, WeightsErrorKind::Truncated { .. }));
}

#[test]
fn every_flipped_byte_is_refused() {
    let s = random_policy(&[4, 8, 7], WeightType::Int8, 7);
    let bytes = encode_weights(&s);
    let n = bytes.len();
    // Bytes the structural pass reads: the header counts and each layer header (the control
    // period is a value, behind the checksum).
    let structural: Vec<(usize, usize)> = std::iter::once((0, CONTROL_PERIOD_OFFSET))
        .chain((0..s.layers.len()).map(|l| (layer_offset(&s, l), layer_offset(&s, l) + LAYER_HEADER_BYTES)))
        .collect();
    let mut p = Box::new(Policy::new());
    let mut b = bytes.clone();
    for k in 0..n {
        for bit in [0x01u8, 0x10, 0x80] {
            b[k] ^= bit;
            let e = p.load(&b).expect_err("a damaged file was accepted");
            assert!(!p.is_loaded());
            if !structural.iter().any(|&(a, b)| (a..b).contains(&k)) {
                // Values and the trailer: the checksum is checked before any value is read.
                assert_eq!((e.field, e.offset), (Field::Crc32, n - 4), "byte {k}: {e}");
                assert!(matches!(e.kind, WeightsErrorKind::ChecksumMismatch { .. }), "byte {k}: {e}");
            }
            b[k] ^= bit;
        }
    }
    p.load(&b).unwrap();
    assert!(err(&{
        let mut c = bytes.clone();
        c[30] ^= 4;
        c
    })
    .to_string()
    .contains("checksum mismatch"));
}

#[test]
fn a_refused_file_empties_the_storage() {
    let mut p = Box::new(Policy::new());
    p.load(&encode_weights(&constant_policy(&[4, 8, 7], 2))).unwrap();
    assert!(p.is_loaded());
    assert!(p.load(b"MRDPOLCY").is_err());
    assert!(!p.is_loaded());
    assert_eq!(p.levels_a(), &[] as &[f64]);
    assert_eq!(p.layers(), &[]);
    assert_eq!(p.control_period_s(), 0.0);
    // Refused by a value after the period: the period is not kept either.
    p.load(&encode_weights(&constant_policy(&[4, 8, 7], 2))).unwrap();
    let mut s = spec();
    s.header.levels_a[6] = f64::NAN;
    assert!(p.load(&encode_weights(&s)).is_err());
    assert_eq!(p.control_period_s(), 0.0);
}

#[test]
fn messages_name_field_layer_and_offset() {
    let mut s = spec();
    s.layers[1].bias[2] = f32::NAN;
    let e = err(&encode_weights(&s));
    let text = e.to_string();
    assert!(text.starts_with(&format!("bias[2] of layer 1 at byte {}: must be finite", e.offset)), "{text}");
}

#[test]
fn max_file_bytes_is_the_largest_valid_file() {
    use policy_runner::weights::MAX_FILE_BYTES;
    let mut sizes = vec![MAX_INPUTS];
    sizes.extend(std::iter::repeat_n(MAX_WIDTH, MAX_LAYERS - 1));
    sizes.push(MAX_LEVELS);
    let mut largest = 0;
    for weight_type in [WeightType::F32, WeightType::Int8, WeightType::Int16] {
        let bytes = encode_weights(&random_policy(&sizes, weight_type, 3));
        let mut policy = Box::new(Policy::new());
        policy.load(&bytes).unwrap();
        largest = largest.max(bytes.len());
    }
    assert_eq!(largest, MAX_FILE_BYTES);
    assert_eq!(MAX_FILE_BYTES, 413_712);
}

/// Issue 15: a `Policy` sized at build time for the paper's network holds only its weights,
/// decides exactly as the default-capacity one, and refuses a larger network by name.
#[test]
fn a_policy_sized_for_the_network_decides_the_same_and_refuses_larger_ones() {
    use policy_runner::weights::{weight_slots, MAX_WEIGHT_SLOTS};
    use policy_runner::PolicyController;
    const PAPER: usize = weight_slots(&[4, 64, 64, 64, 7]);
    assert_eq!(PAPER, 64 * 4 + 64 * 64 + 64 * 64 + 32 * 64); // outputs padded to blocks of 32
    assert_eq!(std::mem::size_of::<Policy<PAPER>>(), std::mem::size_of::<Policy<0>>() + 4 * PAPER);
    assert!(std::mem::size_of::<Policy<PAPER>>() < 52 * 1024, "{}", std::mem::size_of::<Policy<PAPER>>());
    assert_eq!(std::mem::size_of::<Policy>(), std::mem::size_of::<Policy<MAX_WEIGHT_SLOTS>>());

    let bytes = encode_weights(&random_policy(&[4, 64, 64, 64, 7], WeightType::Int8, 5));
    let full = load(&bytes).unwrap();
    let mut sized = Box::new(Policy::<PAPER>::sized());
    sized.load(&bytes).unwrap();
    let (mut a, mut b) = (PolicyController::new(&full), PolicyController::new(&*sized));
    for k in 0..500 {
        let obs: Vec<f64> = (0..4).map(|i| ((k * 7 + i * 13) % 41) as f64 / 20.0 - 1.0).collect();
        let scaled: Vec<f64> = obs.iter().zip(full.obs_scale()).map(|(v, s)| v * s).collect();
        assert_eq!(a.decide(&scaled), b.decide(&scaled));
    }
    let wider = encode_weights(&random_policy(&[4, 64, 96, 64, 7], WeightType::F32, 5));
    let e = sized.load(&wider).unwrap_err();
    let needed = weight_slots(&[4, 64, 96, 64, 7]);
    assert_eq!(e.kind, WeightsErrorKind::ExceedsCapacity { needed, capacity: PAPER }, "{e}");
    assert!(e.to_string().contains(&format!("needs {needed} weight slots, more than the {PAPER}")), "{e}");
    assert!(!sized.is_loaded());
}
