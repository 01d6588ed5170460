//! The closed-loop log (CSV, `docs/weights-format.md`), parsed line by line without
//! allocation: [`LogColumns::parse_header`] finds the columns by name, then
//! [`LogColumns::parse_row`] turns a data line into the raw observables and the optional
//! time, action and current. The paper's four observation columns are required; the
//! `previous_current_a` and `wheel_acc_mps2` columns of the longer observation kinds are
//! read when present.
//!
//! Lines are classified by [`line_kind`]: `#` comments and blank lines are skipped by callers;
//! the first other line is the header. A trailing `\r` is ignored, fields are trimmed of
//! spaces and tabs, and a field may be quoted (`"..."`, with `""` for a quote) so that a
//! free-text `run` column can hold commas. Unknown columns are ignored. An optional column that
//! is present but empty in a row reads as absent.

use mrd_core::env::{MAX_OBSERVATION_SIZE, OBSERVATION_NAMES, OBSERVATION_SIZE};

/// Longest line a reader accepts, bytes (without its `\n`): a reader streams the log one line
/// at a time in a buffer of this size, so its memory does not grow with the file.
pub const MAX_LINE_BYTES: usize = 65_536;

/// The observation columns, in the order of `mrd_core::env::observe` (its names).
pub const OBSERVATION_COLUMNS: [&str; MAX_OBSERVATION_SIZE] = OBSERVATION_NAMES;
/// How many of [`OBSERVATION_COLUMNS`] every log must have (the paper's observation).
pub const REQUIRED_OBSERVATION_COLUMNS: usize = OBSERVATION_SIZE;
/// Time of the decision, s (optional).
pub const TIME_COLUMN: &str = "time_s";
/// Level chosen by the recorded controller (optional).
pub const ACTION_COLUMN: &str = "action";
/// Current it commanded, A (optional).
pub const CURRENT_COLUMN: &str = "current_a";
/// Damper force over the following period, N (optional, not read).
pub const FORCE_COLUMN: &str = "force_n";
/// Which run a row belongs to (optional, not read).
pub const RUN_COLUMN: &str = "run";

/// What a line of the file is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineKind {
    /// Empty or only whitespace.
    Blank,
    /// Starts with `#`.
    Comment,
    /// The header or a data row.
    Content,
}

/// What a line is.
pub fn line_kind(line: &str) -> LineKind {
    // A UTF-8 byte-order mark may open the file; it is not part of the first line.
    let line = line.strip_prefix('\u{feff}').unwrap_or(line);
    let t = line.trim_matches([' ', '\t', '\r']);
    if t.is_empty() {
        LineKind::Blank
    } else if line.starts_with('#') {
        LineKind::Comment
    } else {
        LineKind::Content
    }
}

/// Up to 24 bytes of an offending field, for messages.
#[derive(Clone, Copy, PartialEq, Eq)]
pub struct Snippet {
    bytes: [u8; 24],
    len: u8,
    truncated: bool,
}

impl Snippet {
    /// The start of `text` (cut at a character boundary).
    pub fn of(text: &str) -> Self {
        let mut n = text.len().min(24);
        while n > 0 && !text.is_char_boundary(n) {
            n -= 1;
        }
        let mut bytes = [0u8; 24];
        for (d, s) in bytes.iter_mut().zip(text.as_bytes().iter().take(n)) {
            *d = *s;
        }
        Self { bytes, len: n as u8, truncated: n < text.len() }
    }

    /// The text held.
    pub fn as_str(&self) -> &str {
        let b = self.bytes.get(..usize::from(self.len)).unwrap_or(&[]);
        core::str::from_utf8(b).unwrap_or("")
    }
}

impl core::fmt::Debug for Snippet {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{:?}{}", self.as_str(), if self.truncated { "..." } else { "" })
    }
}

impl core::fmt::Display for Snippet {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        core::fmt::Debug::fmt(self, f)
    }
}

/// What was wrong with a log line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogErrorKind {
    /// A required column is missing from the header.
    MissingColumn,
    /// A column the reader uses appears twice in the header.
    DuplicateColumn {
        /// 1-based number of its first occurrence.
        first: usize,
    },
    /// The row has another number of fields than the header.
    FieldCount {
        /// Fields in the row.
        found: usize,
        /// Fields in the header.
        expected: usize,
    },
    /// A required value is empty.
    Empty,
    /// Not a number.
    NotANumber {
        /// The field.
        text: Snippet,
    },
    /// Not a non-negative integer (the `action` column).
    NotAnAction {
        /// The field.
        text: Snippet,
    },
    /// A quoted field is not closed.
    UnterminatedQuote,
    /// Something other than spaces between a closing quote and the next comma.
    TextAfterQuote,
}

/// A refused log line; callers add the file name and line number.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogError {
    /// 1-based column number, when the error is about one column.
    pub column: Option<usize>,
    /// The column's name, when it is one the reader knows.
    pub name: Option<&'static str>,
    /// What was wrong.
    pub kind: LogErrorKind,
}

impl core::fmt::Display for LogError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match (self.column, self.name) {
            (Some(c), Some(n)) => write!(f, "column {c} ({n}): ")?,
            (Some(c), None) => write!(f, "column {c}: ")?,
            (None, Some(n)) => write!(f, "column {n}: ")?,
            (None, None) => {}
        }
        match self.kind {
            LogErrorKind::MissingColumn => write!(f, "required column missing from the header"),
            LogErrorKind::DuplicateColumn { first } => {
                write!(f, "appears twice in the header (first as column {first})")
            }
            LogErrorKind::FieldCount { found, expected } => {
                write!(f, "the row has {found} fields, the header {expected}")
            }
            LogErrorKind::Empty => write!(f, "empty value"),
            LogErrorKind::NotANumber { text } => write!(f, "{text} is not a number"),
            LogErrorKind::NotAnAction { text } => write!(f, "{text} is not a level index (a non-negative integer)"),
            LogErrorKind::UnterminatedQuote => write!(f, "unterminated quoted field"),
            LogErrorKind::TextAfterQuote => write!(f, "text after the closing quote of a field"),
        }
    }
}

#[cfg(feature = "std")]
impl std::error::Error for LogError {}

/// The fields of a CSV line (quote-aware, trimmed; quoted fields are returned without their
/// outer quotes, a doubled `""` inside is left as is).
struct Fields<'a> {
    rest: Option<&'a str>,
}

impl<'a> Fields<'a> {
    fn new(line: &'a str) -> Self {
        Self { rest: Some(line.strip_suffix('\r').unwrap_or(line)) }
    }
}

impl<'a> Iterator for Fields<'a> {
    type Item = Result<&'a str, LogErrorKind>;

    fn next(&mut self) -> Option<Self::Item> {
        let rest = self.rest?;
        let trimmed = rest.trim_start_matches([' ', '\t']);
        if let Some(body) = trimmed.strip_prefix('"') {
            // Find the closing quote (a doubled quote is an escaped one).
            let bytes = body.as_bytes();
            let mut k = 0;
            let close = loop {
                match bytes.get(k) {
                    None => {
                        self.rest = None;
                        return Some(Err(LogErrorKind::UnterminatedQuote));
                    }
                    Some(b'"') if bytes.get(k + 1) == Some(&b'"') => k += 2,
                    Some(b'"') => break k,
                    Some(_) => k += 1,
                }
            };
            let field = body.get(..close).unwrap_or("");
            let after = body.get(close + 1..).unwrap_or("");
            let end = after.find(',').unwrap_or(after.len());
            if !after.get(..end).unwrap_or("").trim_matches([' ', '\t', '\r']).is_empty() {
                self.rest = None;
                return Some(Err(LogErrorKind::TextAfterQuote));
            }
            self.rest = after.find(',').and_then(|c| after.get(c + 1..));
            Some(Ok(field))
        } else {
            match rest.find(',') {
                Some(c) => {
                    self.rest = rest.get(c + 1..);
                    Some(Ok(rest.get(..c).unwrap_or("").trim_matches([' ', '\t'])))
                }
                None => {
                    self.rest = None;
                    Some(Ok(rest.trim_matches([' ', '\t'])))
                }
            }
        }
    }
}

/// Where the columns the reader uses are (0-based) and how many fields a row has.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LogColumns {
    /// Column of each observable; the first [`REQUIRED_OBSERVATION_COLUMNS`] are always there.
    observation: [Option<usize>; MAX_OBSERVATION_SIZE],
    time_s: Option<usize>,
    action: Option<usize>,
    current_a: Option<usize>,
    count: usize,
}

/// One data row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow {
    /// Raw observables in the order of [`OBSERVATION_COLUMNS`] (may be NaN/inf: the controller
    /// decides what to do with them); those of columns the log lacks are 0 (see
    /// [`LogColumns::observation_count`]).
    pub raw: [f64; MAX_OBSERVATION_SIZE],
    /// `time_s`, when the column exists and the field is not empty.
    pub time_s: Option<f64>,
    /// `action`, likewise.
    pub action: Option<u32>,
    /// `current_a`, likewise.
    pub current_a: Option<f64>,
}

fn parse_f64(text: &str, column: usize, name: &'static str) -> Result<f64, LogError> {
    text.parse::<f64>().map_err(|_| LogError {
        column: Some(column + 1),
        name: Some(name),
        kind: LogErrorKind::NotANumber { text: Snippet::of(text) },
    })
}

impl LogColumns {
    /// The columns of `header` (the first non-comment, non-blank line; a UTF-8 byte-order mark
    /// is ignored).
    pub fn parse_header(header: &str) -> Result<Self, LogError> {
        let header = header.strip_prefix('\u{feff}').unwrap_or(header);
        let mut observation = [None; MAX_OBSERVATION_SIZE];
        let (mut time_s, mut action, mut current_a) = (None, None, None);
        let mut count = 0usize;
        for (idx, field) in Fields::new(header).enumerate() {
            let name = field.map_err(|kind| LogError { column: Some(idx + 1), name: None, kind })?;
            count = idx + 1;
            let slot: Option<(&mut Option<usize>, &'static str)> =
                match OBSERVATION_COLUMNS.iter().position(|c| *c == name) {
                    Some(k) => observation.get_mut(k).zip(OBSERVATION_COLUMNS.get(k).copied()),
                    None => match name {
                        TIME_COLUMN => Some((&mut time_s, TIME_COLUMN)),
                        ACTION_COLUMN => Some((&mut action, ACTION_COLUMN)),
                        CURRENT_COLUMN => Some((&mut current_a, CURRENT_COLUMN)),
                        _ => None,
                    },
                };
            if let Some((slot, known)) = slot {
                if let Some(first) = *slot {
                    return Err(LogError {
                        column: Some(idx + 1),
                        name: Some(known),
                        kind: LogErrorKind::DuplicateColumn { first: first + 1 },
                    });
                }
                *slot = Some(idx);
            }
        }
        for (src, name) in observation.iter().zip(OBSERVATION_COLUMNS).take(REQUIRED_OBSERVATION_COLUMNS) {
            src.ok_or(LogError { column: None, name: Some(name), kind: LogErrorKind::MissingColumn })?;
        }
        Ok(Self { observation, time_s, action, current_a, count })
    }

    /// How many leading [`OBSERVATION_COLUMNS`] the log has (at least
    /// [`REQUIRED_OBSERVATION_COLUMNS`]): a policy of up to this many inputs can replay it.
    pub fn observation_count(&self) -> usize {
        self.observation.iter().take_while(|c| c.is_some()).count()
    }

    /// The first observation column the log lacks, if any.
    pub fn first_missing_observation(&self) -> Option<&'static str> {
        OBSERVATION_COLUMNS.get(self.observation_count()).copied()
    }

    /// Fields per row.
    pub fn count(&self) -> usize {
        self.count
    }

    /// True when the log records the controller's actions.
    pub fn has_action(&self) -> bool {
        self.action.is_some()
    }

    /// True when the log has a `time_s` column.
    pub fn has_time(&self) -> bool {
        self.time_s.is_some()
    }

    /// The values of the data line `line`.
    pub fn parse_row(&self, line: &str) -> Result<LogRow, LogError> {
        let mut row = LogRow { raw: [0.0; MAX_OBSERVATION_SIZE], time_s: None, action: None, current_a: None };
        let mut n = 0usize;
        for (idx, field) in Fields::new(line).enumerate() {
            let text = field.map_err(|kind| LogError { column: Some(idx + 1), name: None, kind })?;
            n = idx + 1;
            if idx >= self.count {
                continue;
            }
            if let Some(k) = self.observation.iter().position(|&c| c == Some(idx)) {
                let name = OBSERVATION_COLUMNS.get(k).copied().unwrap_or("");
                if text.is_empty() {
                    return Err(LogError { column: Some(idx + 1), name: Some(name), kind: LogErrorKind::Empty });
                }
                if let Some(slot) = row.raw.get_mut(k) {
                    *slot = parse_f64(text, idx, name)?;
                }
            } else if text.is_empty() {
                // An empty optional field reads as absent.
            } else if Some(idx) == self.time_s {
                row.time_s = Some(parse_f64(text, idx, TIME_COLUMN)?);
            } else if Some(idx) == self.current_a {
                row.current_a = Some(parse_f64(text, idx, CURRENT_COLUMN)?);
            } else if Some(idx) == self.action {
                row.action = Some(text.parse::<u32>().map_err(|_| LogError {
                    column: Some(idx + 1),
                    name: Some(ACTION_COLUMN),
                    kind: LogErrorKind::NotAnAction { text: Snippet::of(text) },
                })?);
            }
        }
        if n != self.count {
            // Name the first missing (or first extra) column.
            let idx = n.min(self.count);
            let name =
                self.observation.iter().position(|&c| c == Some(idx)).and_then(|k| OBSERVATION_COLUMNS.get(k)).copied();
            return Err(LogError {
                column: Some(idx + 1),
                name,
                kind: LogErrorKind::FieldCount { found: n, expected: self.count },
            });
        }
        Ok(row)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::format;

    const HEADER: &str =
        "time_s,run,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,action,current_a,force_n";

    #[test]
    fn header_and_rows() {
        let cols = LogColumns::parse_header(HEADER).unwrap();
        assert!(cols.has_action() && cols.has_time());
        assert_eq!(cols.count(), 9);
        let row = cols.parse_row("0.001,\"C, seed 1\",1.5,-0.25,0.5,1e-3,3,1.5,12\r").unwrap();
        assert_eq!(row.raw, [1.5, -0.25, 0.5, 1e-3, 0.0, 0.0, 0.0]);
        assert_eq!(cols.observation_count(), 4);
        assert_eq!(cols.first_missing_observation(), Some("previous_current_a"));
        let six = LogColumns::parse_header(
            "wheel_acc_mps2,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,previous_current_a",
        )
        .unwrap();
        assert_eq!(six.observation_count(), 6);
        assert_eq!(six.parse_row("7,1,2,3,4,1.5").unwrap().raw, [1.0, 2.0, 3.0, 4.0, 1.5, 7.0, 0.0]);
        assert_eq!(six.first_missing_observation(), Some("coil_current_a"));
        let seven = LogColumns::parse_header(
            "coil_current_a,wheel_acc_mps2,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m,previous_current_a",
        )
        .unwrap();
        assert_eq!(seven.observation_count(), 7);
        assert_eq!(seven.parse_row("0.8,7,1,2,3,4,1.5").unwrap().raw, [1.0, 2.0, 3.0, 4.0, 1.5, 7.0, 0.8]);
        // Without previous_current_a, wheel_acc_mps2 alone does not lengthen the prefix.
        let gap =
            LogColumns::parse_header("wheel_acc_mps2,body_acc_mps2,body_vel_mps,wheel_vel_mps,suspension_deflection_m")
                .unwrap();
        assert_eq!(gap.observation_count(), 4);
        assert_eq!(row.time_s, Some(0.001));
        assert_eq!(row.action, Some(3));
        assert_eq!(row.current_a, Some(1.5));
        let row = cols.parse_row("0.002,x,nan,inf,-inf,0,,,").unwrap();
        assert!(row.raw[0].is_nan() && row.raw[1] == f64::INFINITY && row.raw[2] == f64::NEG_INFINITY);
        assert_eq!(row.action, None);
    }

    #[test]
    fn errors_name_the_column() {
        let cols = LogColumns::parse_header(HEADER).unwrap();
        let e = cols.parse_row("0.001,r,1.5,abc,0.5,1e-3,3,1.5,12").unwrap_err();
        assert_eq!((e.column, e.name), (Some(4), Some("body_vel_mps")));
        assert_eq!(format!("{e}"), "column 4 (body_vel_mps): \"abc\" is not a number");
        let e = cols.parse_row("0.001,r,1.5,1,0.5,1e-3,-3,1.5,12").unwrap_err();
        assert_eq!(e.name, Some("action"));
        let e = cols.parse_row("0.001,r,1.5,1,0.5").unwrap_err();
        assert_eq!(e.kind, LogErrorKind::FieldCount { found: 5, expected: 9 });
        assert_eq!(format!("{e}"), "column 6 (suspension_deflection_m): the row has 5 fields, the header 9");
        let e = cols.parse_row("0.001,r,1.5,1,0.5,1e-3,3,1.5,12,extra").unwrap_err();
        assert_eq!((e.column, e.name), (Some(10), None));
        let e = cols.parse_row("0.001,r,,1,0.5,1e-3,3,1.5,12").unwrap_err();
        assert_eq!((e.column, e.kind), (Some(3), LogErrorKind::Empty));
        let e = cols.parse_row("0.001,\"r,1.5,1,0.5,1e-3,3,1.5,12").unwrap_err();
        assert_eq!(e.kind, LogErrorKind::UnterminatedQuote);
        let e = cols.parse_row("0.001,r,\"1.5\"garbage,1,0.5,1e-3,3,1.5,12").unwrap_err();
        assert_eq!(e.kind, LogErrorKind::TextAfterQuote);
        assert!(cols.parse_row("0.001,r,\"1.5\" ,1,0.5,1e-3,3,1.5,12").is_ok());
        let e = LogColumns::parse_header("body_acc_mps2,body_vel_mps,wheel_vel_mps").unwrap_err();
        assert_eq!((e.name, e.kind), (Some("suspension_deflection_m"), LogErrorKind::MissingColumn));
        let e = LogColumns::parse_header("action,body_acc_mps2,body_vel_mps,wheel_vel_mps,action").unwrap_err();
        assert_eq!(e.kind, LogErrorKind::DuplicateColumn { first: 1 });
        assert_eq!(format!("{}", Snippet::of("ééééééééééééééééé")), "\"éééééééééééé\"...");
    }

    #[test]
    fn line_kinds() {
        assert_eq!(line_kind("\u{feff}# comment after a byte-order mark"), LineKind::Comment);
        assert_eq!(line_kind("# comment"), LineKind::Comment);
        assert_eq!(line_kind("  \r"), LineKind::Blank);
        assert_eq!(line_kind("a,b"), LineKind::Content);
    }
}
