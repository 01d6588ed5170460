//! Output helpers: atomic files, a minimal JSON object writer, number formatting.

use crate::CliError;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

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
        if dest.is_dir() {
            return Err(CliError::Io(format!("{}: is a directory, not a file name", dest.display())));
        }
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
        match self.writer.as_mut() {
            Some(w) => w.write_all(text.as_bytes()).map_err(|e| io_error("write failed", &self.tmp, &e)),
            None => Err(CliError::Io(format!("{}: already closed", self.tmp.display()))),
        }
    }

    /// Flushes, fsyncs and renames over the destination (and fsyncs the directory where the
    /// platform allows it).
    pub fn commit(mut self) -> Result<(), CliError> {
        let writer = self.writer.take().ok_or_else(|| CliError::Io("already committed".to_owned()))?;
        let file = writer.into_inner().map_err(|e| io_error("write failed", &self.tmp, e.error()))?;
        file.sync_all().map_err(|e| io_error("fsync failed", &self.tmp, &e))?;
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
