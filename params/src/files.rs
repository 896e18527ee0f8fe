//! Reading the files the host takes from outside (parameter, model,
//! trajectory and candump log files) with the same guards everywhere: a
//! size limit per kind of file (so that `/dev/zero` or a wrong multi-GB file
//! is an error, not an out-of-memory kill) and a clear message for bytes
//! that are not UTF-8 text, naming the file, the line and the byte offset.

use crate::error::FileError;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// Largest parameter file (1 MiB; the defaults are under 2 KiB).
pub const PARAMS_MAX_BYTES: u64 = 1 << 20;
/// Largest model file (64 MiB; the largest model of the paper is ~100 KiB).
pub const MODEL_MAX_BYTES: u64 = 64 << 20;
/// Largest trajectory CSV (256 MiB, some 5 million samples).
pub const TRAJECTORY_MAX_BYTES: u64 = 256 << 20;
/// Largest candump log (512 MiB, some 10 million frames).
pub const LOG_MAX_BYTES: u64 = 512 << 20;

/// `s` with every control character escaped (`\n`, `\u{1b}`, ...): error
/// messages quote the input, and a newline or a terminal escape sequence in
/// a damaged file must not turn the one-line error into several lines or
/// into commands to the terminal.
pub fn printable(s: &str) -> String {
    s.chars()
        .flat_map(|c| {
            let esc = c.is_control().then(|| c.escape_default());
            let plain = (!c.is_control()).then_some(c);
            esc.into_iter().flatten().chain(plain)
        })
        .collect()
}

/// Reads at most `limit` bytes of `path`; a longer file is an error naming
/// `what` it should have been.
pub fn read_bytes(path: &Path, what: &str, limit: u64) -> Result<Vec<u8>, FileError> {
    let io = |source| FileError::Io {
        path: path.to_path_buf(),
        source,
    };
    let file = std::fs::File::open(path).map_err(io)?;
    let mut bytes = Vec::new();
    // `take` rather than the metadata length: special files (/dev/zero, a
    // pipe) report 0 and never end.
    file.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(FileError::TooLarge {
            path: path.to_path_buf(),
            what: what.to_string(),
            limit,
        });
    }
    Ok(bytes)
}

/// Checks that `bytes` are UTF-8 text; the error names the file, the line
/// and the offset of the first bad byte.
pub fn utf8(bytes: Vec<u8>, origin: &str, what: &str) -> Result<String, FileError> {
    String::from_utf8(bytes).map_err(|e| {
        let at = e.utf8_error().valid_up_to();
        let line = 1 + e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count();
        FileError::NotText {
            origin: origin.to_string(),
            line,
            offset: at,
            byte: e.as_bytes()[at],
            what: what.to_string(),
        }
    })
}

/// [`read_bytes`] then [`utf8`].
pub fn read_text(path: &Path, what: &str, limit: u64) -> Result<String, FileError> {
    let bytes = read_bytes(path, what, limit)?;
    utf8(bytes, &path.display().to_string(), what)
}

/// The directory an output file goes into (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// The temporary name [`write_atomic`] and [`OutputFile`] write to before
/// the rename: in the same directory (so the rename is atomic), hidden,
/// unique per process and call.
fn temp_path(path: &Path) -> PathBuf {
    static N: AtomicU64 = AtomicU64::new(0);
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".into());
    parent_dir(path).join(format!(
        ".{name}.{}.{}.tmp",
        std::process::id(),
        N.fetch_add(1, Ordering::Relaxed)
    ))
}

/// Checks, before a command does its work, that `path` can be written: its
/// directory exists and is writable (a temporary file is created there and
/// removed), and `path` is not a directory. Nothing at `path` is touched.
pub fn check_output(path: &Path) -> Result<(), FileError> {
    let err = |message: String| FileError::Output {
        path: path.to_path_buf(),
        message,
    };
    if path.as_os_str().is_empty() {
        return Err(err("empty path".into()));
    }
    if path.is_dir() {
        return Err(err("is a directory".into()));
    }
    let dir = parent_dir(path);
    if !dir.is_dir() {
        return Err(err(format!("directory {} does not exist", dir.display())));
    }
    let probe = temp_path(path);
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(&probe)
    {
        Ok(_) => {
            let _ = std::fs::remove_file(&probe);
            Ok(())
        }
        Err(e) => Err(err(format!(
            "directory {} is not writable ({e})",
            dir.display()
        ))),
    }
}

/// [`check_output`] for every path of a command (`None`s skipped); also
/// refuses two outputs on the same path.
pub fn check_outputs<'a>(
    paths: impl IntoIterator<Item = Option<&'a Path>>,
) -> Result<(), FileError> {
    let mut seen: Vec<&Path> = Vec::new();
    for p in paths.into_iter().flatten() {
        check_output(p)?;
        if seen.contains(&p) {
            return Err(FileError::Output {
                path: p.to_path_buf(),
                message: "given for two outputs".into(),
            });
        }
        seen.push(p);
    }
    Ok(())
}

/// An output file written under a temporary name in the same directory and
/// renamed to its path by [`OutputFile::commit`]: until then (a refused or
/// interrupted command, an error half-way) an existing file at the path is
/// untouched, and no half-written file appears there. Dropped without
/// commit, the temporary file is removed.
#[derive(Debug)]
pub struct OutputFile {
    path: PathBuf,
    tmp: PathBuf,
    file: Option<std::io::BufWriter<std::fs::File>>,
}

impl OutputFile {
    /// Creates the temporary file for `path`.
    pub fn create(path: &Path) -> Result<Self, FileError> {
        let tmp = temp_path(path);
        let file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|source| FileError::Io {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(OutputFile {
            path: path.to_path_buf(),
            tmp,
            file: Some(std::io::BufWriter::new(file)),
        })
    }

    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes, syncs and renames the temporary file to the path.
    pub fn commit(mut self) -> Result<(), FileError> {
        let io = |source| FileError::Io {
            path: self.path.clone(),
            source,
        };
        if let Some(w) = self.file.take() {
            let f = w.into_inner().map_err(|e| io(e.into_error()))?;
            f.sync_all().map_err(io)?;
        }
        std::fs::rename(&self.tmp, &self.path).map_err(io)
    }
}

impl std::io::Write for OutputFile {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match self.file.as_mut() {
            Some(f) => f.write(buf),
            None => Err(std::io::ErrorKind::BrokenPipe.into()),
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match self.file.as_mut() {
            Some(f) => f.flush(),
            None => Ok(()),
        }
    }
}

impl Drop for OutputFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `path` through a temporary file and a rename
/// ([`OutputFile`]): an existing file is replaced whole or not at all.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), FileError> {
    use std::io::Write;
    let mut f = OutputFile::create(path)?;
    f.write_all(bytes).map_err(|source| FileError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    f.commit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_are_checked_and_replaced_whole() {
        let dir = std::env::temp_dir().join(format!("files-out-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.csv");
        std::fs::write(&p, "old").unwrap();
        check_output(&p).unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        let missing = dir.join("nope").join("a.csv");
        let e = check_output(&missing).unwrap_err().to_string();
        assert!(e.contains("does not exist"), "{e}");
        assert!(check_output(&dir).is_err());
        assert!(check_outputs([Some(p.as_path()), Some(p.as_path())]).is_err());
        {
            use std::io::Write;
            let mut f = OutputFile::create(&p).unwrap();
            f.write_all(b"half").unwrap();
            // Dropped without commit: the old file stays, no temp file left.
        }
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "old");
        write_atomic(&p, b"new").unwrap();
        assert_eq!(std::fs::read_to_string(&p).unwrap(), "new");
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 1);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn utf8_errors_name_line_and_offset() {
        let e = utf8(b"ab\ncd\n\xffx".to_vec(), "f.toml", "parameter file")
            .unwrap_err()
            .to_string();
        assert_eq!(
            e,
            "f.toml:3: not UTF-8 text (bad byte 0xff at offset 6): not a parameter file?"
        );
        assert_eq!(utf8(b"ok".to_vec(), "f", "x").unwrap(), "ok");
    }

    #[test]
    fn printable_escapes_control_characters_only() {
        assert_eq!(printable("a\nb\r\u{1b}[31mé\t"), "a\\nb\\r\\u{1b}[31mé\\t");
        assert_eq!(printable("plain `text` 1.5"), "plain `text` 1.5");
    }

    #[test]
    fn special_files_hit_the_limit() {
        let e = read_bytes(Path::new("/dev/zero"), "model file", 1000).unwrap_err();
        assert_eq!(
            e.to_string(),
            "/dev/zero: too large for a model file (more than 1000 bytes)"
        );
    }
}
