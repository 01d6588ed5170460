//! Output helpers: the output-path rules, atomic files, bounded reads, a minimal JSON object
//! writer, number formatting.
//!
//! Every output obeys the same rules ([`check_output`]), checked before any work is done: it is
//! none of the command's inputs (same resolved path, or same device and inode, which catches
//! hard links and symlinks), it is not an existing directory, symlink, device, FIFO or socket,
//! and its name does not end in `/`. It is then written atomically ([`AtomicFile`]).

use super::CliError;
use std::borrow::ToOwned;
use std::format;
use std::fs::File;
use std::io::{BufWriter, Read, Write};
use std::path::{Path, PathBuf};
use std::string::{String, ToString};
use std::vec::Vec;

/// The resolved form of `path`: its directory resolved (symlinks, `..`) and its file name
/// appended, so that a path that does not exist yet still compares.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = std::fs::canonicalize(path) {
        return Some(p);
    }
    let name = path.file_name()?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    Some(std::fs::canonicalize(dir).ok()?.join(name))
}

/// `(device, inode)` of what `path` names (following symlinks), where the platform has them.
#[cfg(unix)]
fn file_id(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt as _;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

#[cfg(not(unix))]
fn file_id(_path: &Path) -> Option<(u64, u64)> {
    None
}

/// True when `a` and `b` name the same file: the same resolved path, or the same device and
/// inode.
pub fn same_file(a: &Path, b: &Path) -> bool {
    if let (Some(x), Some(y)) = (resolved(a), resolved(b)) {
        if x == y {
            return true;
        }
    }
    matches!((file_id(a), file_id(b)), (Some(x), Some(y)) if x == y)
}

/// Refuses (exit 2) an output `out` given as `flag` that is one of `inputs` (`(flag, path)`),
/// names a directory (an existing one, or a name ending in `/`), or exists and is not a regular
/// file (a symlink, a device, a FIFO, a socket): replacing any of those would lose data or
/// break a link.
pub fn check_output(flag: &str, out: &Path, inputs: &[(&str, &Path)]) -> Result<(), CliError> {
    let shown = out.display();
    let text = out.as_os_str().to_string_lossy();
    if text.is_empty() {
        return Err(CliError::Usage(format!("{flag}: empty file name")));
    }
    if text.ends_with('/') || text.ends_with(std::path::MAIN_SEPARATOR) {
        return Err(CliError::Usage(format!("{flag} {shown}: names a directory; give a file name")));
    }
    for (in_flag, input) in inputs {
        if same_file(out, input) {
            return Err(CliError::Usage(format!(
                "{flag} {shown}: is the same file as {in_flag} {}; refusing to overwrite an input",
                input.display()
            )));
        }
    }
    match std::fs::symlink_metadata(out) {
        Ok(m) if m.is_dir() => Err(CliError::Usage(format!("{flag} {shown}: is a directory, not a file name"))),
        Ok(m) if !m.file_type().is_file() => Err(CliError::Usage(format!(
            "{flag} {shown}: exists and is not a regular file (a symlink, device, FIFO or socket); \
             refusing to replace it"
        ))),
        _ => Ok(()),
    }
}

/// The bytes of `path`, at most `limit` of them: a longer file (or an endless device such as
/// `/dev/zero`) is refused after reading `limit + 1` bytes, with `what` in the message.
pub fn read_bounded(path: &Path, limit: usize, what: &str) -> Result<Vec<u8>, CliError> {
    let file = File::open(path).map_err(|e| CliError::Io(format!("{}: cannot read: {e}", path.display())))?;
    let mut bytes = Vec::new();
    file.take(limit as u64 + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| CliError::Io(format!("{}: cannot read: {e}", path.display())))?;
    if bytes.len() > limit {
        return Err(CliError::BadWeights(format!(
            "{}: longer than the largest valid {what} ({limit} bytes); refused after reading {} bytes",
            path.display(),
            limit + 1
        )));
    }
    Ok(bytes)
}

/// A file written to a temporary name in the destination's directory and renamed over the
/// destination by [`AtomicFile::commit`] after an fsync; dropped uncommitted, it is removed.
pub struct AtomicFile {
    tmp: PathBuf,
    dest: PathBuf,
    writer: Option<BufWriter<File>>,
    /// The temporary file still exists (not yet renamed over the destination).
    pending: bool,
}

fn io_error(what: &str, path: &Path, e: &std::io::Error) -> CliError {
    CliError::Io(format!("{}: {what}: {e}", path.display()))
}

impl AtomicFile {
    /// Starts writing `dest`.
    pub fn create(dest: &Path) -> Result<Self, CliError> {
        let name = dest
            .file_name()
            .ok_or_else(|| CliError::Usage(format!("{}: not a file name", dest.display())))?
            .to_string_lossy()
            .into_owned();
        let dir = match dest.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        check_output("output", dest, &[])?;
        let tmp = dir.join(format!(".{name}.tmp.{}", std::process::id()));
        // create_new: never follow or reuse something already at the temporary name.
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| io_error("cannot create a temporary file here", &tmp, &e))?;
        Ok(Self { tmp, dest: dest.to_path_buf(), writer: Some(BufWriter::new(file)), pending: true })
    }

    /// Appends `text`.
    pub fn write(&mut self, text: &str) -> Result<(), CliError> {
        self.write_bytes(text.as_bytes())
    }

    /// Appends `bytes`.
    pub fn write_bytes(&mut self, bytes: &[u8]) -> Result<(), CliError> {
        match self.writer.as_mut() {
            Some(w) => w.write_all(bytes).map_err(|e| self.write_error(&e)),
            None => Err(CliError::Io(format!("{}: already closed", self.tmp.display()))),
        }
    }

    /// A failed write, naming the destination and the temporary file (a full disk, say).
    fn write_error(&self, e: &std::io::Error) -> CliError {
        CliError::Io(format!("{}: write failed (temporary file {}): {e}", self.dest.display(), self.tmp.display()))
    }

    /// Flushes, fsyncs and renames over the destination (and fsyncs the directory where the
    /// platform allows it).
    pub fn commit(mut self) -> Result<(), CliError> {
        let writer = self.writer.take().ok_or_else(|| CliError::Io("already committed".to_owned()))?;
        let file = writer.into_inner().map_err(|e| self.write_error(e.error()))?;
        file.sync_all().map_err(|e| self.write_error(&e))?;
        drop(file);
        std::fs::rename(&self.tmp, &self.dest).map_err(|e| io_error("cannot rename into place", &self.dest, &e))?;
        self.pending = false;
        if let Some(dir) = self.dest.parent() {
            let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
            // Best effort: directories cannot be opened for syncing everywhere.
            if let Ok(d) = File::open(dir) {
                let _ = d.sync_all();
            }
        }
        Ok(())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        drop(self.writer.take());
        if self.pending {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// An f64 that reads back to the same bits (shortest round-trip form); `null` for non-finite
/// values in JSON.
pub fn json_f64(x: f64) -> String {
    if x.is_finite() {
        format!("{x:?}")
    } else {
        "null".to_owned()
    }
}

/// A JSON string literal.
pub fn json_str(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// A JSON object built key by key (values already encoded), printed with two-space indents.
#[derive(Default)]
pub struct JsonObject {
    items: Vec<(String, String)>,
}

impl JsonObject {
    /// An empty object.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds an encoded value.
    pub fn raw(&mut self, key: &str, value: String) -> &mut Self {
        self.items.push((key.to_owned(), value));
        self
    }
    /// Adds a number.
    pub fn num(&mut self, key: &str, value: f64) -> &mut Self {
        self.raw(key, json_f64(value))
    }
    /// Adds an integer.
    pub fn int(&mut self, key: &str, value: u64) -> &mut Self {
        self.raw(key, value.to_string())
    }
    /// Adds a string.
    pub fn str(&mut self, key: &str, value: &str) -> &mut Self {
        self.raw(key, json_str(value))
    }
    /// The object, indented by `indent` levels.
    pub fn render(&self, indent: usize) -> String {
        if self.items.is_empty() {
            return "{}".to_owned();
        }
        let pad = "  ".repeat(indent + 1);
        let body: Vec<String> = self.items.iter().map(|(k, v)| format!("{pad}{}: {v}", json_str(k))).collect();
        format!("{{\n{}\n{}}}", body.join(",\n"), "  ".repeat(indent))
    }
}

/// An f64 with 17 significant digits (the log format's precision): reads back exactly.
pub fn sig17(x: f64) -> String {
    format!("{x:.16e}")
}

/// An f64 in its shortest round-trip form (`NaN`, `inf` and `-inf` for non-finite values).
pub fn short(x: f64) -> String {
    format!("{x:?}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn output_rules() {
        let dir = std::env::temp_dir().join(format!("policy-runner-output-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let input = dir.join("in.csv");
        std::fs::write(&input, "x\n").unwrap();
        std::fs::hard_link(&input, dir.join("hard.csv")).unwrap();
        std::os::unix::fs::symlink(&input, dir.join("link.csv")).unwrap();
        let inputs = [("--log", input.as_path())];
        let refused = |p: &Path| matches!(check_output("--out", p, &inputs), Err(CliError::Usage(_)));
        assert!(refused(&input));
        assert!(refused(&dir.join("hard.csv")), "a hard link is the same file");
        assert!(refused(&dir.join("link.csv")), "a symlink is the same file (and not a regular file)");
        assert!(refused(&dir.join(".").join("in.csv")));
        assert!(refused(&dir), "a directory");
        assert!(refused(Path::new("/dev/null")), "a device");
        assert!(refused(Path::new("newdir/")), "a name ending in /");
        assert!(refused(Path::new("")));
        assert!(check_output("--out", &dir.join("new.csv"), &inputs).is_ok());
        assert!(same_file(&input, &dir.join("hard.csv")) && !same_file(&input, &dir.join("new.csv")));
        let bytes = read_bounded(&input, 2, "log");
        assert_eq!(bytes.unwrap(), b"x\n");
        assert!(matches!(read_bounded(&input, 1, "log"), Err(CliError::BadWeights(_))));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn formats() {
        assert_eq!(json_str("a\"b\\c\n\u{1}"), "\"a\\\"b\\\\c\\n\\u0001\"");
        assert_eq!(json_f64(f64::NAN), "null");
        assert_eq!(json_f64(0.1), "0.1");
        let x = 0.1 + 0.2;
        assert_eq!(sig17(x).parse::<f64>().unwrap().to_bits(), x.to_bits());
        assert_eq!(sig17(1.5), "1.5000000000000000e0");
        let mut o = JsonObject::new();
        o.int("a", 1).str("b", "x");
        assert_eq!(o.render(0), "{\n  \"a\": 1,\n  \"b\": \"x\"\n}");
    }
}
