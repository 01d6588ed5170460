//! The weights file (format v1, `docs/weights-format.md`): parsing from a byte slice into the
//! fixed-capacity [`Policy`], and every refusal as a [`WeightsError`] naming the field, the
//! layer and the byte offset.
//!
//! Parsing is done in two passes so that a damaged file gets the most useful message: the
//! first walks the header and the layer headers (magic, version, byte order, counts, layer
//! dimensions and codes) and so learns the length the file must have; then the length and the
//! CRC-32 trailer are checked; only then are the values read, validated and stored. A flipped
//! byte inside the values is therefore reported as a checksum mismatch, not as a strange
//! value. Nothing here allocates, indexes without a check or overflows on a length.

use crate::crc32::crc32;
use crate::inference::LANES;
use crate::int_policy::INT_FORMAT_VERSION;

/// The first eight bytes of every weights file.
pub const MAGIC: [u8; 8] = *b"MRDPOLCY";
/// The format version this crate reads and writes.
pub const FORMAT_VERSION: u16 = 1;
/// `0xFEFF`, stored little-endian as the bytes `FF FE`.
pub const BYTE_ORDER_MARK: u16 = 0xFEFF;
/// Most observation components.
pub const MAX_INPUTS: usize = 16;
/// Most dense layers.
pub const MAX_LAYERS: usize = 8;
/// Most inputs or outputs of one layer.
pub const MAX_WIDTH: usize = 128;
/// Most current levels (outputs of the last layer).
pub const MAX_LEVELS: usize = 16;
/// Byte offset of `control_period_s` (right after `fallback_level`).
pub const CONTROL_PERIOD_OFFSET: usize = 20;
/// Largest control period a file may declare, s.
pub const MAX_CONTROL_PERIOD_S: f64 = 1.0;
/// Bytes of the fixed header (magic to `control_period_s`).
pub const HEADER_BYTES: usize = 28;
/// Bytes of the fixed part of a layer record (`n_in`, `n_out`, `activation`, `weight_type`).
pub const LAYER_HEADER_BYTES: usize = 6;

/// `n` rounded up to a whole number of SIMD blocks.
const fn padded(n: usize) -> usize {
    n.div_ceil(LANES) * LANES
}

/// Weight slots of the largest model the limits allow: the first layer has at most
/// `MAX_INPUTS` inputs, the last at most `MAX_LEVELS` outputs, every output count is padded to
/// a whole block of [`LANES`].
pub const MAX_WEIGHT_SLOTS: usize =
    MAX_INPUTS * MAX_WIDTH + (MAX_LAYERS - 2) * MAX_WIDTH * MAX_WIDTH + MAX_WIDTH * padded(MAX_LEVELS);

/// Bytes of the largest f32 layer record with `n_in` inputs and `n_out` outputs (an f32 layer
/// is never smaller than a quantised one of the same shape once `n_in >= 2`).
const fn f32_layer_bytes(n_in: usize, n_out: usize) -> usize {
    LAYER_HEADER_BYTES + 4 * n_in * n_out + 4 * n_out
}

/// Size of the largest file the limits allow, bytes: `MAX_INPUTS` inputs and `MAX_LEVELS`
/// levels, `MAX_LAYERS` f32 layers `MAX_INPUTS → MAX_WIDTH → … → MAX_WIDTH → MAX_LEVELS`, and the
/// checksum (413 712 bytes). A reader needs to read no more than this plus one byte to refuse
/// anything longer (such as `/dev/zero`).
pub const MAX_FILE_BYTES: usize = HEADER_BYTES
    + 8 * (2 * MAX_INPUTS + MAX_LEVELS)
    + f32_layer_bytes(MAX_INPUTS, MAX_WIDTH)
    + (MAX_LAYERS - 2) * f32_layer_bytes(MAX_WIDTH, MAX_WIDTH)
    + f32_layer_bytes(MAX_WIDTH, MAX_LEVELS)
    + 4;

/// The field of the file an error is about (named as in the spec).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Field {
    /// `magic`.
    Magic,
    /// `version`.
    Version,
    /// `byte_order`.
    ByteOrder,
    /// `n_inputs`.
    NInputs,
    /// `n_layers`.
    NLayers,
    /// `n_levels`.
    NLevels,
    /// `fallback_level`.
    FallbackLevel,
    /// `control_period_s`.
    ControlPeriodS,
    /// `obs_scale`.
    ObsScale,
    /// `obs_limit`.
    ObsLimit,
    /// `levels_a`.
    LevelsA,
    /// `n_in` of a layer.
    NIn,
    /// `n_out` of a layer.
    NOut,
    /// `activation` of a layer.
    Activation,
    /// `weight_type` of a layer.
    WeightType,
    /// `scales` of a quantised layer.
    Scales,
    /// `weights` of a layer.
    Weights,
    /// `bias` of a layer.
    Bias,
    /// `crc32`, the trailer.
    Crc32,
    /// `obs_quant_mult` (v2).
    ObsQuantMult,
    /// `input_scale` (v2).
    InputScale,
    /// `multiplier` of a v2 layer.
    Multiplier,
    /// `shift` of a v2 layer.
    Shift,
    /// `output_scale` of a v2 layer.
    OutputScale,
}

impl Field {
    /// Every field, in file order.
    pub const ALL: [Field; 24] = [
        Field::Magic,
        Field::Version,
        Field::ByteOrder,
        Field::NInputs,
        Field::NLayers,
        Field::NLevels,
        Field::FallbackLevel,
        Field::ControlPeriodS,
        Field::ObsScale,
        Field::ObsLimit,
        Field::LevelsA,
        Field::NIn,
        Field::NOut,
        Field::Activation,
        Field::WeightType,
        Field::Scales,
        Field::Weights,
        Field::Bias,
        Field::Crc32,
        Field::ObsQuantMult,
        Field::InputScale,
        Field::Multiplier,
        Field::Shift,
        Field::OutputScale,
    ];

    /// The name in the spec.
    pub const fn name(self) -> &'static str {
        match self {
            Field::Magic => "magic",
            Field::Version => "version",
            Field::ByteOrder => "byte_order",
            Field::NInputs => "n_inputs",
            Field::NLayers => "n_layers",
            Field::NLevels => "n_levels",
            Field::FallbackLevel => "fallback_level",
            Field::ControlPeriodS => "control_period_s",
            Field::ObsScale => "obs_scale",
            Field::ObsLimit => "obs_limit",
            Field::LevelsA => "levels_a",
            Field::NIn => "n_in",
            Field::NOut => "n_out",
            Field::Activation => "activation",
            Field::WeightType => "weight_type",
            Field::Scales => "scales",
            Field::Weights => "weights",
            Field::Bias => "bias",
            Field::Crc32 => "crc32",
            Field::ObsQuantMult => "obs_quant_mult",
            Field::InputScale => "input_scale",
            Field::Multiplier => "multiplier",
            Field::Shift => "shift",
            Field::OutputScale => "output_scale",
        }
    }
}

impl core::fmt::Display for Field {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// What was wrong (the field and place are in [`WeightsError`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WeightsErrorKind {
    /// The file does not start with `MRDPOLCY`.
    BadMagic,
    /// A version other than [`FORMAT_VERSION`].
    UnsupportedVersion {
        /// The version found.
        found: u16,
    },
    /// The byte-order mark reads `FE FF`: a big-endian file.
    BigEndian,
    /// The byte-order mark is neither `FF FE` nor `FE FF`.
    BadByteOrder {
        /// The mark read little-endian.
        found: u16,
    },
    /// The file ends inside this field.
    Truncated {
        /// Length of the file, bytes.
        file_len: usize,
    },
    /// Bytes follow the checksum.
    TrailingBytes {
        /// How many.
        extra: usize,
    },
    /// A count or dimension outside its limits.
    CountOutOfRange {
        /// The value found.
        value: u32,
        /// Smallest allowed.
        min: u32,
        /// Largest allowed.
        max: u32,
    },
    /// `n_in` differs from the previous layer's `n_out` (or `n_inputs` for the first layer).
    DoesNotChain {
        /// The value found.
        value: u32,
        /// The value required.
        expected: u32,
    },
    /// The last layer's `n_out` differs from `n_levels`.
    LastLayerMismatch {
        /// `n_out` found.
        value: u32,
        /// `n_levels`.
        n_levels: u32,
    },
    /// An activation or weight-type code this version does not define.
    UnknownCode {
        /// The code found.
        value: u8,
    },
    /// The last layer has an activation (it must give the raw logits).
    LastLayerActivation {
        /// The code found.
        value: u8,
    },
    /// `fallback_level` is not a level.
    FallbackOutOfRange {
        /// The value found.
        value: u16,
        /// `n_levels`.
        n_levels: u16,
    },
    /// NaN or infinite.
    NonFinite {
        /// The value found.
        value: f64,
    },
    /// Must be strictly greater than zero.
    NotPositive {
        /// The value found.
        value: f64,
    },
    /// Must be zero or greater.
    Negative {
        /// The value found.
        value: f64,
    },
    /// Above the largest allowed value.
    TooLarge {
        /// The value found.
        value: f64,
        /// Largest allowed.
        max: f64,
    },
    /// A level not above the previous one.
    NotIncreasing {
        /// The level found, A.
        value: f64,
        /// The level before it, A.
        previous: f64,
    },
    /// An integer of a v2 file outside its range (`min..=max`).
    IntOutOfRange {
        /// The value found.
        value: i64,
        /// Smallest allowed.
        min: i64,
        /// Largest allowed.
        max: i64,
    },
    /// A quantised weight outside `-limit..=limit`.
    QuantOutOfRange {
        /// The integer found.
        value: i32,
        /// 127 (int8) or 32767 (int16).
        limit: i32,
    },
    /// A padding byte of a blocked v2 layer that is not zero.
    NonZeroPadding {
        /// The byte found, as int8.
        value: i64,
    },
    /// The stored CRC-32 differs from the one of the bytes before it.
    ChecksumMismatch {
        /// Stored in the file.
        stored: u32,
        /// Computed.
        computed: u32,
    },
    /// The model does not fit the storage: cannot happen within the limits for the default
    /// [`Policy`]; a `Policy<SLOTS>` sized for another network refuses a larger one.
    ExceedsCapacity {
        /// Weight slots the model needs.
        needed: usize,
        /// Weight slots this `Policy` holds.
        capacity: usize,
    },
}

/// A refused weights file: what was wrong, in which field (element `index` of an array field,
/// of layer `layer`, counted from 0), at which byte offset from the start of the file.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WeightsError {
    /// The field.
    pub field: Field,
    /// The layer, for fields of a layer record.
    pub layer: Option<usize>,
    /// The element, for array fields (`weights` counts row-major `(out, in)`).
    pub index: Option<usize>,
    /// Byte offset of the field (or element) in the file.
    pub offset: usize,
    /// What was wrong.
    pub kind: WeightsErrorKind,
}

impl core::fmt::Display for WeightsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{}", self.field)?;
        if let Some(i) = self.index {
            write!(f, "[{i}]")?;
        }
        if let Some(l) = self.layer {
            write!(f, " of layer {l}")?;
        }
        write!(f, " at byte {}: ", self.offset)?;
        match self.kind {
            WeightsErrorKind::BadMagic => write!(f, "not a policy weights file (expected magic \"MRDPOLCY\")"),
            WeightsErrorKind::UnsupportedVersion { found } => {
                write!(
                    f,
                    "version {found} is not supported here (this reader knows version {FORMAT_VERSION}; version \
                     {INT_FORMAT_VERSION} is the integer-only format, read by policy_runner::int_policy::IntPolicy)"
                )
            }
            WeightsErrorKind::BigEndian => {
                write!(f, "big-endian file (bytes FE FF); the format is little-endian (FF FE)")
            }
            WeightsErrorKind::BadByteOrder { found } => {
                write!(f, "byte-order mark 0x{found:04X} is invalid (expected 0xFEFF, bytes FF FE)")
            }
            WeightsErrorKind::Truncated { file_len } => {
                write!(f, "the file ends here (truncated: {file_len} bytes)")
            }
            WeightsErrorKind::TrailingBytes { extra } => write!(f, "{extra} unexpected byte(s) follow the checksum"),
            WeightsErrorKind::CountOutOfRange { value, min, max } => {
                write!(f, "{value} is out of range (allowed {min}..={max})")
            }
            WeightsErrorKind::DoesNotChain { value, expected } => write!(
                f,
                "{value} does not chain: the layer's input must be {expected} (n_inputs or the previous layer's n_out)"
            ),
            WeightsErrorKind::LastLayerMismatch { value, n_levels } => {
                write!(f, "the last layer has {value} outputs but n_levels is {n_levels}")
            }
            WeightsErrorKind::UnknownCode { value } => write!(f, "unknown code {value}"),
            WeightsErrorKind::LastLayerActivation { value } => {
                write!(f, "the last layer must have no activation (0), got {value}")
            }
            WeightsErrorKind::FallbackOutOfRange { value, n_levels } => {
                write!(f, "level {value} does not exist (n_levels is {n_levels})")
            }
            WeightsErrorKind::NonFinite { value } => write!(f, "must be finite, got {value}"),
            WeightsErrorKind::NotPositive { value } => write!(f, "must be > 0, got {value}"),
            WeightsErrorKind::Negative { value } => write!(f, "must be >= 0, got {value}"),
            WeightsErrorKind::TooLarge { value, max } => write!(f, "must be <= {max}, got {value}"),
            WeightsErrorKind::NotIncreasing { value, previous } => {
                write!(f, "levels must be strictly increasing, got {value} after {previous}")
            }
            WeightsErrorKind::IntOutOfRange { value, min, max } => {
                write!(f, "{value} is outside {min}..={max}")
            }
            WeightsErrorKind::QuantOutOfRange { value, limit } => {
                write!(f, "quantised weight {value} is outside -{limit}..={limit}")
            }
            WeightsErrorKind::NonZeroPadding { value } => {
                write!(f, "padding of the blocked layout must be 0, got {value}")
            }
            WeightsErrorKind::ChecksumMismatch { stored, computed } => {
                write!(f, "checksum mismatch (stored 0x{stored:08X}, computed 0x{computed:08X}): the file is damaged")
            }
            WeightsErrorKind::ExceedsCapacity { needed, capacity } => {
                write!(f, "the model needs {needed} weight slots, more than the {capacity} this Policy holds")
            }
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for WeightsError {}

/// Activation of a layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// Identity (code 0).
    None,
    /// `max(y, 0)` (code 1); NaN stays NaN.
    Relu,
}

impl Activation {
    /// The code in the file.
    pub const fn code(self) -> u8 {
        match self {
            Activation::None => 0,
            Activation::Relu => 1,
        }
    }
    /// The activation of `code`.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(Activation::None),
            1 => Some(Activation::Relu),
            _ => None,
        }
    }
}

/// How the weights of a layer are stored in the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WeightType {
    /// f32 (code 0).
    F32,
    /// int8 with one f32 scale per output (code 1).
    Int8,
    /// int16 with one f32 scale per output (code 2).
    Int16,
}

impl WeightType {
    /// The code in the file.
    pub const fn code(self) -> u8 {
        match self {
            WeightType::F32 => 0,
            WeightType::Int8 => 1,
            WeightType::Int16 => 2,
        }
    }
    /// The type of `code`.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0 => Some(WeightType::F32),
            1 => Some(WeightType::Int8),
            2 => Some(WeightType::Int16),
            _ => None,
        }
    }
    /// Bytes per stored weight.
    pub const fn bytes(self) -> usize {
        match self {
            WeightType::F32 => 4,
            WeightType::Int8 => 1,
            WeightType::Int16 => 2,
        }
    }
    /// True for the quantised types (which carry `scales`).
    pub const fn is_quantised(self) -> bool {
        !matches!(self, WeightType::F32)
    }
    /// Largest magnitude of a stored integer (`None` for f32).
    pub const fn quant_limit(self) -> Option<i32> {
        match self {
            WeightType::F32 => None,
            WeightType::Int8 => Some(127),
            WeightType::Int16 => Some(32_767),
        }
    }
    /// Short name (`f32`, `int8`, `int16`).
    pub const fn name(self) -> &'static str {
        match self {
            WeightType::F32 => "f32",
            WeightType::Int8 => "int8",
            WeightType::Int16 => "int16",
        }
    }
}

/// Shape and kind of one dense layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LayerInfo {
    /// Inputs.
    pub n_in: usize,
    /// Outputs.
    pub n_out: usize,
    /// Activation.
    pub activation: Activation,
    /// Storage type in the file.
    pub weight_type: WeightType,
}

const EMPTY_LAYER: LayerInfo =
    LayerInfo { n_in: 0, n_out: 0, activation: Activation::None, weight_type: WeightType::F32 };

/// A parsed policy in fixed-capacity storage (no heap). The default, `Policy` =
/// `Policy<MAX_WEIGHT_SLOTS>`, takes about 427 KB (`4 × MAX_WEIGHT_SLOTS` bytes of weights
/// plus 12 KB of tables) whatever the model, because every limit-sized model must fit: box it
/// (`Box::new(Policy::new())`) or put it in a `static` (the constructor is `const`) rather
/// than on a small stack; then [`Policy::load`] fills it in place. For a network fixed at build
/// time, `Policy::<{ weight_slots(&[4, 64, 64, 64, 7]) }>::sized()` holds just that network's
/// weights ([`weight_slots`]; 50 KB for that one, 41 KB of it weights) and refuses a larger file with
/// [`WeightsErrorKind::ExceedsCapacity`].
///
/// Weights are held transposed into blocks of [`LANES`] outputs (`[block][input][lane]`,
/// padded with zeros) so the forward pass vectorises across outputs while keeping the
/// spec's summation order per output. Quantised weights are held as the f32 values of their
/// integers (exact for int8 and int16), so every weight type uses the same arithmetic:
/// `q · x` in f32 is the same product whether `q` is read as an integer or as its f32 value.
#[derive(Clone)]
pub struct Policy<const SLOTS: usize = MAX_WEIGHT_SLOTS> {
    pub(crate) n_inputs: usize,
    pub(crate) n_layers: usize,
    pub(crate) n_levels: usize,
    pub(crate) fallback_level: usize,
    pub(crate) control_period_s: f64,
    pub(crate) obs_scale: [f64; MAX_INPUTS],
    pub(crate) obs_limit: [f64; MAX_INPUTS],
    pub(crate) levels_a: [f64; MAX_LEVELS],
    pub(crate) layers: [LayerInfo; MAX_LAYERS],
    /// First slot of each layer in `weights`.
    pub(crate) layer_start: [usize; MAX_LAYERS],
    pub(crate) scales: [[f32; MAX_WIDTH]; MAX_LAYERS],
    pub(crate) biases: [[f32; MAX_WIDTH]; MAX_LAYERS],
    pub(crate) weights: [f32; SLOTS],
    file_len: usize,
    crc32: u32,
}

impl<const SLOTS: usize> core::fmt::Debug for Policy<SLOTS> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Policy")
            .field("n_inputs", &self.n_inputs)
            .field("layers", &self.layers())
            .field("levels_a", &self.levels_a())
            .field("fallback_level", &self.fallback_level)
            .field("control_period_s", &self.control_period_s)
            .field("file_len", &self.file_len)
            .field("crc32", &self.crc32)
            .finish_non_exhaustive()
    }
}

impl<const SLOTS: usize> Default for Policy<SLOTS> {
    fn default() -> Self {
        Self::sized()
    }
}

/// The weight slots a network of layer sizes `sizes` (`[n_inputs, hidden…, n_levels]`) needs
/// in a [`Policy`]: each layer's outputs padded to whole blocks of [`LANES`], times its inputs.
pub const fn weight_slots(sizes: &[usize]) -> usize {
    let mut total = 0;
    let mut k = 1;
    while k < sizes.len() {
        total += padded(sizes[k]) * sizes[k - 1];
        k += 1;
    }
    total
}

/// Where in the file a value sits, for error messages.
#[derive(Clone, Copy)]
pub(crate) struct Loc {
    field: Field,
    layer: Option<usize>,
}

impl Loc {
    pub(crate) const fn header(field: Field) -> Self {
        Self { field, layer: None }
    }
    pub(crate) const fn layer(field: Field, layer: usize) -> Self {
        Self { field, layer: Some(layer) }
    }
    pub(crate) const fn err(self, offset: usize, index: Option<usize>, kind: WeightsErrorKind) -> WeightsError {
        WeightsError { field: self.field, layer: self.layer, index, offset, kind }
    }
}

/// Copies `N` bytes (the caller passes exactly `N`; a shorter slice leaves zeros, never panics).
pub(crate) fn array<const N: usize>(s: &[u8]) -> [u8; N] {
    let mut a = [0u8; N];
    for (d, b) in a.iter_mut().zip(s) {
        *d = *b;
    }
    a
}

/// A cursor over the file that reports where it runs out.
pub(crate) struct Reader<'a> {
    pub(crate) bytes: &'a [u8],
    pub(crate) pos: usize,
}

impl<'a> Reader<'a> {
    pub(crate) const fn at(bytes: &'a [u8], pos: usize) -> Self {
        Self { bytes, pos }
    }

    fn truncated(&self, loc: Loc, offset: usize, index: Option<usize>) -> WeightsError {
        loc.err(offset, index, WeightsErrorKind::Truncated { file_len: self.bytes.len() })
    }

    /// The next `n` bytes of element `index` of `loc`.
    pub(crate) fn take(&mut self, n: usize, loc: Loc, index: Option<usize>) -> Result<&'a [u8], WeightsError> {
        let start = self.pos;
        let end = start.checked_add(n).ok_or_else(|| self.truncated(loc, start, index))?;
        let s = self.bytes.get(start..end).ok_or_else(|| self.truncated(loc, start, index))?;
        self.pos = end;
        Ok(s)
    }

    pub(crate) fn u8(&mut self, loc: Loc) -> Result<u8, WeightsError> {
        Ok(array::<1>(self.take(1, loc, None)?)[0])
    }
    pub(crate) fn u16(&mut self, loc: Loc) -> Result<u16, WeightsError> {
        Ok(u16::from_le_bytes(array(self.take(2, loc, None)?)))
    }
    pub(crate) fn u32(&mut self, loc: Loc) -> Result<u32, WeightsError> {
        Ok(u32::from_le_bytes(array(self.take(4, loc, None)?)))
    }

    /// Skips `count` elements of `size` bytes; when the file ends inside, names the first
    /// incomplete element.
    pub(crate) fn skip_array(&mut self, count: usize, size: usize, loc: Loc) -> Result<(), WeightsError> {
        let start = self.pos;
        let total = count.checked_mul(size).ok_or_else(|| self.truncated(loc, start, None))?;
        let end = start.checked_add(total).ok_or_else(|| self.truncated(loc, start, None))?;
        if end > self.bytes.len() {
            let have = self.bytes.len().saturating_sub(start);
            let index = have / size.max(1);
            return Err(self.truncated(loc, start.saturating_add(index.saturating_mul(size)), Some(index)));
        }
        self.pos = end;
        Ok(())
    }
}

/// The `version` field of `bytes` when they start with the magic and are long enough.
pub fn file_version(bytes: &[u8]) -> Option<u16> {
    if bytes.get(..MAGIC.len())? != MAGIC {
        return None;
    }
    Some(u16::from_le_bytes(array(bytes.get(8..10)?)))
}

/// Offsets learnt by the structural pass.
#[derive(Clone, Copy)]
struct LayerLayout {
    info: LayerInfo,
    /// Offset of `scales` (quantised layers) or `weights`.
    values_offset: usize,
}

struct Layout {
    n_inputs: usize,
    n_layers: usize,
    n_levels: usize,
    fallback_level: usize,
    layers: [LayerLayout; MAX_LAYERS],
    /// Weight slots the model needs in a [`Policy`] ([`weight_slots`] of its sizes).
    weight_slots: usize,
    crc32: u32,
}

pub(crate) fn count(value: u16, min: u32, max: u32, loc: Loc, offset: usize) -> Result<usize, WeightsError> {
    let v = u32::from(value);
    if v < min || v > max {
        return Err(loc.err(offset, None, WeightsErrorKind::CountOutOfRange { value: v, min, max }));
    }
    Ok(usize::from(value))
}

/// The counts of a file's fixed header (both versions).
#[derive(Debug, Clone, Copy)]
pub(crate) struct HeaderCounts {
    pub n_inputs: usize,
    pub n_layers: usize,
    pub n_levels: usize,
    pub fallback_level: usize,
}

/// The fixed header both versions share, checked for a file of format `version`: magic,
/// version, byte order, the counts and the fallback level; the reader is left after
/// `control_period_s` (a value, read and checked in pass 2, behind the checksum).
pub(crate) fn read_header(bytes: &[u8], version: u16) -> Result<(Reader<'_>, HeaderCounts), WeightsError> {
    let magic = Loc::header(Field::Magic);
    let prefix = bytes.get(..MAGIC.len()).unwrap_or(bytes);
    if !MAGIC.starts_with(prefix) {
        return Err(magic.err(0, None, WeightsErrorKind::BadMagic));
    }
    let mut r = Reader::at(bytes, 0);
    r.take(MAGIC.len(), magic, None)?;

    let found_version = r.u16(Loc::header(Field::Version))?;
    let bom_offset = r.pos;
    let bom = r.u16(Loc::header(Field::ByteOrder));
    match bom {
        Ok(0xFFFE) => return Err(Loc::header(Field::ByteOrder).err(bom_offset, None, WeightsErrorKind::BigEndian)),
        _ if found_version != version => {
            return Err(Loc::header(Field::Version).err(
                8,
                None,
                WeightsErrorKind::UnsupportedVersion { found: found_version },
            ))
        }
        Err(e) => return Err(e),
        Ok(found) if found != BYTE_ORDER_MARK => {
            return Err(Loc::header(Field::ByteOrder).err(bom_offset, None, WeightsErrorKind::BadByteOrder { found }))
        }
        Ok(_) => {}
    }

    let mut header_count = |field: Field, max: usize| -> Result<usize, WeightsError> {
        let offset = r.pos;
        let loc = Loc::header(field);
        count(r.u16(loc)?, 1, max as u32, loc, offset)
    };
    let n_inputs = header_count(Field::NInputs, MAX_INPUTS)?;
    let n_layers = header_count(Field::NLayers, MAX_LAYERS)?;
    let n_levels = header_count(Field::NLevels, MAX_LEVELS)?;
    let fallback_offset = r.pos;
    let fallback = r.u16(Loc::header(Field::FallbackLevel))?;
    if usize::from(fallback) >= n_levels {
        return Err(Loc::header(Field::FallbackLevel).err(
            fallback_offset,
            None,
            WeightsErrorKind::FallbackOutOfRange { value: fallback, n_levels: n_levels as u16 },
        ));
    }
    r.take(8, Loc::header(Field::ControlPeriodS), None)?;
    Ok((r, HeaderCounts { n_inputs, n_layers, n_levels, fallback_level: usize::from(fallback) }))
}

/// The head of layer record `l` (both versions): `n_in` (chained to `expected_in`), `n_out`
/// (`n_levels` for the last layer), the activation (none for the last) and the raw
/// `weight_type` code with its offset, which the version's reader interprets.
pub(crate) fn read_layer_head(
    r: &mut Reader<'_>,
    l: usize,
    expected_in: usize,
    counts: &HeaderCounts,
) -> Result<(usize, usize, Activation, u8, usize), WeightsError> {
    let last = l + 1 == counts.n_layers;
    let off = r.pos;
    let loc = Loc::layer(Field::NIn, l);
    let n_in = count(r.u16(loc)?, 1, MAX_WIDTH as u32, loc, off)?;
    if n_in != expected_in {
        return Err(loc.err(
            off,
            None,
            WeightsErrorKind::DoesNotChain { value: n_in as u32, expected: expected_in as u32 },
        ));
    }
    let off = r.pos;
    let loc = Loc::layer(Field::NOut, l);
    let n_out = count(r.u16(loc)?, 1, MAX_WIDTH as u32, loc, off)?;
    if last && n_out != counts.n_levels {
        return Err(loc.err(
            off,
            None,
            WeightsErrorKind::LastLayerMismatch { value: n_out as u32, n_levels: counts.n_levels as u32 },
        ));
    }
    let off = r.pos;
    let loc = Loc::layer(Field::Activation, l);
    let code = r.u8(loc)?;
    let activation =
        Activation::from_code(code).ok_or(loc.err(off, None, WeightsErrorKind::UnknownCode { value: code }))?;
    if last && activation != Activation::None {
        return Err(loc.err(off, None, WeightsErrorKind::LastLayerActivation { value: code }));
    }
    let type_offset = r.pos;
    let type_code = r.u8(Loc::layer(Field::WeightType, l))?;
    Ok((n_in, n_out, activation, type_code, type_offset))
}

/// The trailer (both versions): the CRC-32 of everything before it, and nothing after it.
/// Returns the stored checksum.
pub(crate) fn read_trailer(bytes: &[u8], r: &mut Reader<'_>) -> Result<u32, WeightsError> {
    let crc_offset = r.pos;
    let crc_loc = Loc::header(Field::Crc32);
    let stored = r.u32(crc_loc)?;
    if r.pos < bytes.len() {
        return Err(crc_loc.err(r.pos, None, WeightsErrorKind::TrailingBytes { extra: bytes.len() - r.pos }));
    }
    let computed = crc32(bytes.get(..crc_offset).unwrap_or(&[]));
    if stored != computed {
        return Err(crc_loc.err(crc_offset, None, WeightsErrorKind::ChecksumMismatch { stored, computed }));
    }
    Ok(stored)
}

/// Pass 1: header, layer headers, length and checksum.
fn structure(bytes: &[u8]) -> Result<Layout, WeightsError> {
    let (mut r, counts) = read_header(bytes, FORMAT_VERSION)?;
    let HeaderCounts { n_inputs, n_layers, n_levels, fallback_level } = counts;
    r.skip_array(n_inputs, 8, Loc::header(Field::ObsScale))?;
    r.skip_array(n_inputs, 8, Loc::header(Field::ObsLimit))?;
    r.skip_array(n_levels, 8, Loc::header(Field::LevelsA))?;

    let empty = LayerLayout { info: EMPTY_LAYER, values_offset: 0 };
    let mut layers = [empty; MAX_LAYERS];
    let mut expected_in = n_inputs;
    let mut slots = 0usize;
    for (l, slot) in layers.iter_mut().enumerate().take(n_layers) {
        let (n_in, n_out, activation, code, off) = read_layer_head(&mut r, l, expected_in, &counts)?;
        slots += padded(n_out) * n_in;
        let loc = Loc::layer(Field::WeightType, l);
        let weight_type =
            WeightType::from_code(code).ok_or(loc.err(off, None, WeightsErrorKind::UnknownCode { value: code }))?;
        let values_offset = r.pos;
        if weight_type.is_quantised() {
            r.skip_array(n_out, 4, Loc::layer(Field::Scales, l))?;
        }
        // n_in, n_out <= 128: the product cannot overflow.
        r.skip_array(n_out * n_in, weight_type.bytes(), Loc::layer(Field::Weights, l))?;
        r.skip_array(n_out, 4, Loc::layer(Field::Bias, l))?;
        *slot = LayerLayout { info: LayerInfo { n_in, n_out, activation, weight_type }, values_offset };
        expected_in = n_out;
    }
    let crc32 = read_trailer(bytes, &mut r)?;
    Ok(Layout { n_inputs, n_layers, n_levels, fallback_level, layers, weight_slots: slots, crc32 })
}

/// `control_period_s` at the reader (both versions: finite, `> 0`, at most
/// [`MAX_CONTROL_PERIOD_S`]).
pub(crate) fn read_control_period(r: &mut Reader<'_>) -> Result<f64, WeightsError> {
    let loc = Loc::header(Field::ControlPeriodS);
    let offset = r.pos;
    let period = f64::from_le_bytes(array(r.take(8, loc, None)?));
    let kind = if !period.is_finite() {
        Some(WeightsErrorKind::NonFinite { value: period })
    } else if period <= 0.0 {
        Some(WeightsErrorKind::NotPositive { value: period })
    } else if period > MAX_CONTROL_PERIOD_S {
        Some(WeightsErrorKind::TooLarge { value: period, max: MAX_CONTROL_PERIOD_S })
    } else {
        None
    };
    match kind {
        Some(kind) => Err(loc.err(offset, None, kind)),
        None => Ok(period),
    }
}

/// Reads an f64 array of `dst.len()` elements at the reader, each finite and then checked by
/// `check` (which may compare with the previous element).
pub(crate) fn read_f64s(
    r: &mut Reader<'_>,
    dst: &mut [f64],
    loc: Loc,
    mut check: impl FnMut(f64, Option<f64>) -> Option<WeightsErrorKind>,
) -> Result<(), WeightsError> {
    let mut previous = None;
    for (i, slot) in dst.iter_mut().enumerate() {
        let off = r.pos;
        let v = f64::from_le_bytes(array(r.take(8, loc, Some(i))?));
        if !v.is_finite() {
            return Err(loc.err(off, Some(i), WeightsErrorKind::NonFinite { value: v }));
        }
        if let Some(kind) = check(v, previous) {
            return Err(loc.err(off, Some(i), kind));
        }
        *slot = v;
        previous = Some(v);
    }
    Ok(())
}

pub(crate) fn read_f32(r: &mut Reader<'_>, loc: Loc, i: usize) -> Result<f32, WeightsError> {
    let off = r.pos;
    let v = f32::from_le_bytes(array(r.take(4, loc, Some(i))?));
    if !v.is_finite() {
        return Err(loc.err(off, Some(i), WeightsErrorKind::NonFinite { value: f64::from(v) }));
    }
    Ok(v)
}

pub(crate) fn positive(v: f64, _previous: Option<f64>) -> Option<WeightsErrorKind> {
    (v <= 0.0).then_some(WeightsErrorKind::NotPositive { value: v })
}

impl Policy {
    /// Empty storage of the default capacity (any model within the limits): no layers, no
    /// levels (see [`Policy::is_loaded`]). `const`, so it can initialise a `static`.
    pub const fn new() -> Self {
        Self::sized()
    }
}

impl<const SLOTS: usize> Policy<SLOTS> {
    /// Empty storage of `SLOTS` weight slots ([`weight_slots`] of the network it is for).
    pub const fn sized() -> Self {
        Self {
            n_inputs: 0,
            n_layers: 0,
            n_levels: 0,
            fallback_level: 0,
            control_period_s: 0.0,
            obs_scale: [1.0; MAX_INPUTS],
            obs_limit: [0.0; MAX_INPUTS],
            levels_a: [0.0; MAX_LEVELS],
            layers: [EMPTY_LAYER; MAX_LAYERS],
            layer_start: [0; MAX_LAYERS],
            scales: [[1.0; MAX_WIDTH]; MAX_LAYERS],
            biases: [[0.0; MAX_WIDTH]; MAX_LAYERS],
            weights: [0.0; SLOTS],
            file_len: 0,
            crc32: 0,
        }
    }

    /// Parses and validates the weights file `bytes` into this storage, replacing what it held.
    /// On error the storage is left empty ([`Policy::is_loaded`] is false).
    pub fn load(&mut self, bytes: &[u8]) -> Result<(), WeightsError> {
        self.n_layers = 0;
        self.n_levels = 0;
        self.n_inputs = 0;
        self.control_period_s = 0.0;
        let layout = structure(bytes)?;
        match self.store(bytes, &layout) {
            Ok(()) => {
                self.n_inputs = layout.n_inputs;
                self.n_levels = layout.n_levels;
                self.fallback_level = layout.fallback_level;
                self.n_layers = layout.n_layers;
                self.file_len = bytes.len();
                self.crc32 = layout.crc32;
                Ok(())
            }
            Err(e) => {
                self.control_period_s = 0.0;
                Err(e)
            }
        }
    }

    /// Pass 2: every value, validated and stored.
    fn store(&mut self, bytes: &[u8], layout: &Layout) -> Result<(), WeightsError> {
        let mut r = Reader::at(bytes, CONTROL_PERIOD_OFFSET);
        self.control_period_s = read_control_period(&mut r)?;
        let n = layout.n_inputs;
        let m = layout.n_levels;
        read_f64s(&mut r, self.obs_scale.get_mut(..n).unwrap_or(&mut []), Loc::header(Field::ObsScale), positive)?;
        read_f64s(&mut r, self.obs_limit.get_mut(..n).unwrap_or(&mut []), Loc::header(Field::ObsLimit), positive)?;
        read_f64s(&mut r, self.levels_a.get_mut(..m).unwrap_or(&mut []), Loc::header(Field::LevelsA), |v, prev| {
            if v < 0.0 {
                Some(WeightsErrorKind::Negative { value: v })
            } else {
                match prev {
                    Some(p) if v <= p => Some(WeightsErrorKind::NotIncreasing { value: v, previous: p }),
                    _ => None,
                }
            }
        })?;

        let mut start = 0usize;
        for l in 0..layout.n_layers {
            let Some(ll) = layout.layers.get(l) else { break };
            let info = ll.info;
            let (n_in, n_out) = (info.n_in, info.n_out);
            r.pos = ll.values_offset;

            let scales = self.scales.get_mut(l).map(|s| &mut s[..]).unwrap_or(&mut []);
            let loc = Loc::layer(Field::Scales, l);
            for (o, slot) in scales.iter_mut().enumerate() {
                *slot = 1.0;
                if info.weight_type.is_quantised() && o < n_out {
                    let off = r.pos;
                    let s = read_f32(&mut r, loc, o)?;
                    if s <= 0.0 {
                        return Err(loc.err(off, Some(o), WeightsErrorKind::NotPositive { value: f64::from(s) }));
                    }
                    *slot = s;
                }
            }

            let size = padded(n_out).saturating_mul(n_in);
            let end = start.saturating_add(size);
            let pool = self.weights.get_mut(start..end).ok_or(Loc::layer(Field::Weights, l).err(
                ll.values_offset,
                None,
                WeightsErrorKind::ExceedsCapacity { needed: layout.weight_slots, capacity: SLOTS },
            ))?;
            pool.fill(0.0);
            let loc = Loc::layer(Field::Weights, l);
            for o in 0..n_out {
                let block_base = (o / LANES) * n_in * LANES + o % LANES;
                for i in 0..n_in {
                    let index = o * n_in + i;
                    let off = r.pos;
                    let v = match info.weight_type {
                        WeightType::F32 => read_f32(&mut r, loc, index)?,
                        WeightType::Int8 => {
                            let q = i32::from(i8::from_le_bytes(array(r.take(1, loc, Some(index))?)));
                            if q < -127 {
                                return Err(loc.err(
                                    off,
                                    Some(index),
                                    WeightsErrorKind::QuantOutOfRange { value: q, limit: 127 },
                                ));
                            }
                            q as f32
                        }
                        WeightType::Int16 => {
                            let q = i32::from(i16::from_le_bytes(array(r.take(2, loc, Some(index))?)));
                            if q < -32_767 {
                                return Err(loc.err(
                                    off,
                                    Some(index),
                                    WeightsErrorKind::QuantOutOfRange { value: q, limit: 32_767 },
                                ));
                            }
                            q as f32
                        }
                    };
                    if let Some(slot) = pool.get_mut(block_base + i * LANES) {
                        *slot = v;
                    }
                }
            }

            let biases = self.biases.get_mut(l).map(|s| &mut s[..]).unwrap_or(&mut []);
            let loc = Loc::layer(Field::Bias, l);
            for (o, slot) in biases.iter_mut().enumerate() {
                *slot = if o < n_out { read_f32(&mut r, loc, o)? } else { 0.0 };
            }

            if let (Some(slot), Some(first)) = (self.layers.get_mut(l), self.layer_start.get_mut(l)) {
                *slot = info;
                *first = start;
            }
            start = end;
        }
        Ok(())
    }

    /// True once a file has been loaded successfully.
    pub fn is_loaded(&self) -> bool {
        self.n_layers > 0
    }

    /// Observation components.
    pub fn n_inputs(&self) -> usize {
        self.n_inputs
    }

    /// Number of current levels (outputs of the last layer).
    pub fn n_levels(&self) -> usize {
        self.n_levels
    }

    /// The level commanded when the input is invalid.
    pub fn fallback_level(&self) -> usize {
        self.fallback_level
    }

    /// The period at which the controller decides, s (`0 < period <= 1`; 0 before a load).
    pub fn control_period_s(&self) -> f64 {
        self.control_period_s
    }

    /// Divisors of the raw observation.
    pub fn obs_scale(&self) -> &[f64] {
        self.obs_scale.get(..self.n_inputs).unwrap_or(&[])
    }

    /// Valid sensor range `|raw_i| <= obs_limit_i`, raw units.
    pub fn obs_limit(&self) -> &[f64] {
        self.obs_limit.get(..self.n_inputs).unwrap_or(&[])
    }

    /// Current of each level, A.
    pub fn levels_a(&self) -> &[f64] {
        self.levels_a.get(..self.n_levels).unwrap_or(&[])
    }

    /// Number of layers.
    pub fn n_layers(&self) -> usize {
        self.n_layers
    }

    /// Shapes of every layer, input to output.
    pub fn layers(&self) -> &[LayerInfo] {
        self.layers.get(..self.n_layers).unwrap_or(&[])
    }

    /// The real (dequantised) weight of output `o`, input `i` of layer `l`: the stored f32, or
    /// `scale_o · q` for a quantised layer (`None` outside the model).
    pub fn weight(&self, l: usize, o: usize, i: usize) -> Option<f32> {
        let info = self.layers().get(l)?;
        if o >= info.n_out || i >= info.n_in {
            return None;
        }
        let start = *self.layer_start.get(l)?;
        let v = *self.weights.get(start + (o / LANES) * info.n_in * LANES + i * LANES + o % LANES)?;
        let s = if info.weight_type.is_quantised() { *self.scales.get(l)?.get(o)? } else { 1.0 };
        Some(if info.weight_type.is_quantised() { s * v } else { v })
    }

    /// The bias of output `o` of layer `l`.
    pub fn bias(&self, l: usize, o: usize) -> Option<f32> {
        let info = self.layers().get(l)?;
        if o >= info.n_out {
            return None;
        }
        self.biases.get(l)?.get(o).copied()
    }

    /// Length of the file loaded, bytes.
    pub fn file_len(&self) -> usize {
        self.file_len
    }

    /// The file's CRC-32.
    pub fn crc32(&self) -> u32 {
        self.crc32
    }
}
