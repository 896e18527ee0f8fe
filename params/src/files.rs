//! Reading the files the host takes from outside (parameter, model,
//! trajectory and candump log files) with the same guards everywhere: a
//! size limit per kind of file (so that `/dev/zero` or a wrong multi-GB file
//! is an error, not an out-of-memory kill) and a clear message for bytes
//! that are not UTF-8 text, naming the file, the line and the byte offset.

use crate::error::FileError;
use std::io::Read;
use std::path::Path;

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

#[cfg(test)]
mod tests {
    use super::*;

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
