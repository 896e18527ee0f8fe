//! The candump log format (`candump -L`) and the cansend frame syntax.
//!
//! One log line is `(SECONDS.MICROS) IFACE FRAME`, for example
//! `(1436509053.249713) vcan0 123#DEADBEEF`. `FRAME` is the cansend syntax:
//! `III#DD...` with a 3-digit standard or 8-digit extended hex id and 0 to
//! 8 hex bytes (optionally separated by `.`), or `III#R` / `III#Rn` for a
//! remote frame with length `n`. CAN FD frames (`##`) are not supported.

use crate::TimedFrame;
use embedded_can::{ExtendedId, Frame, Id, StandardId};
use shoulder_canopen::CanFrame;
use std::fmt::Write as _;
use std::time::Duration;

/// What is wrong with a frame text.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FrameSyntaxError {
    /// No `#`.
    #[error("expected ID#DATA (e.g. 123#DEADBEEF)")]
    MissingHash,
    /// CAN FD syntax.
    #[error("CAN FD frames (##) are not supported")]
    Fd,
    /// The id is not 3 or 8 hex digits or too large.
    #[error("bad identifier {0:?}: expected 3 hex digits (standard, <= 7FF) or 8 (extended, <= 1FFFFFFF)")]
    BadId(String),
    /// The data is not pairs of hex digits.
    #[error("bad data {0:?}: expected pairs of hex digits")]
    BadData(String),
    /// More than 8 bytes.
    #[error("{0} data bytes: a classic CAN frame carries at most 8")]
    TooLong(usize),
    /// A remote frame length that is not 0..=8.
    #[error("bad remote frame length {0:?}: expected R or R0..R8")]
    BadRemote(String),
}

/// A candump log error, with the line number (1-based).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LogError {
    /// The line is not `(TIME) IFACE FRAME`.
    #[error("line {line}: expected \"(SECONDS.MICROS) IFACE ID#DATA\", got {text:?}")]
    Shape {
        /// Line number.
        line: usize,
        /// The line (shortened).
        text: String,
    },
    /// The timestamp is not a decimal number of seconds.
    #[error("line {line}: bad timestamp {text:?}")]
    Time {
        /// Line number.
        line: usize,
        /// The timestamp text.
        text: String,
    },
    /// The frame text is wrong.
    #[error("line {line}: {source}")]
    Frame {
        /// Line number.
        line: usize,
        /// What is wrong.
        source: FrameSyntaxError,
    },
}

/// One log entry.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LogEntry {
    /// The frame and its time stamp.
    pub frame: TimedFrame,
    /// The interface it was recorded on.
    pub iface: String,
}

fn hex_byte(s: &str) -> Option<u8> {
    if s.len() == 2 && s.bytes().all(|b| b.is_ascii_hexdigit()) {
        u8::from_str_radix(s, 16).ok()
    } else {
        None
    }
}

/// Parses the cansend syntax.
pub fn parse_frame(text: &str) -> Result<CanFrame, FrameSyntaxError> {
    let text = text.trim();
    if text.contains("##") {
        return Err(FrameSyntaxError::Fd);
    }
    let (id_text, data) = text.split_once('#').ok_or(FrameSyntaxError::MissingHash)?;
    let bad_id = || FrameSyntaxError::BadId(id_text.to_string());
    if !id_text.bytes().all(|b| b.is_ascii_hexdigit()) {
        return Err(bad_id());
    }
    let raw = u32::from_str_radix(id_text, 16).map_err(|_| bad_id())?;
    let id: Id = match id_text.len() {
        3 => StandardId::new(raw as u16)
            .filter(|_| raw <= 0x7FF)
            .ok_or_else(bad_id)?
            .into(),
        8 => ExtendedId::new(raw).ok_or_else(bad_id)?.into(),
        _ => return Err(bad_id()),
    };
    if let Some(rest) = data.strip_prefix('R').or_else(|| data.strip_prefix('r')) {
        let len = match rest {
            "" => 0,
            n => n
                .parse::<usize>()
                .ok()
                .filter(|&n| n <= 8 && rest.len() == 1)
                .ok_or_else(|| FrameSyntaxError::BadRemote(data.to_string()))?,
        };
        return CanFrame::new_remote(id, len)
            .ok_or_else(|| FrameSyntaxError::BadRemote(data.to_string()));
    }
    let digits: String = data.chars().filter(|&c| c != '.').collect();
    if !digits.len().is_multiple_of(2) {
        return Err(FrameSyntaxError::BadData(data.to_string()));
    }
    let bytes: Option<Vec<u8>> = (0..digits.len() / 2)
        .map(|i| digits.get(2 * i..2 * i + 2).and_then(hex_byte))
        .collect();
    let bytes = bytes.ok_or_else(|| FrameSyntaxError::BadData(data.to_string()))?;
    if bytes.len() > 8 {
        return Err(FrameSyntaxError::TooLong(bytes.len()));
    }
    CanFrame::new(id, &bytes).ok_or(FrameSyntaxError::TooLong(bytes.len()))
}

/// Formats a frame in cansend syntax (upper-case hex, as candump does).
pub fn format_frame(frame: &CanFrame) -> String {
    let mut s = match frame.id() {
        Id::Standard(id) => format!("{:03X}#", id.as_raw()),
        Id::Extended(id) => format!("{:08X}#", id.as_raw()),
    };
    if frame.is_remote_frame() {
        s.push('R');
        if frame.dlc() > 0 {
            let _ = write!(s, "{}", frame.dlc());
        }
    } else {
        for b in frame.data() {
            let _ = write!(s, "{b:02X}");
        }
    }
    s
}

/// Formats one log line (without the newline).
pub fn format_line(frame: &TimedFrame, iface: &str) -> String {
    format!(
        "({}.{:06}) {} {}",
        frame.time.as_secs(),
        frame.time.subsec_micros(),
        iface,
        format_frame(&frame.frame)
    )
}

fn shorten(s: &str) -> String {
    if s.chars().count() > 60 {
        s.chars().take(60).collect::<String>() + "..."
    } else {
        s.to_string()
    }
}

fn parse_time(t: &str) -> Option<Duration> {
    let (secs, frac) = t.split_once('.').unwrap_or((t, ""));
    if secs.is_empty()
        || !secs.bytes().all(|b| b.is_ascii_digit())
        || !frac.bytes().all(|b| b.is_ascii_digit())
        || frac.len() > 9
    {
        return None;
    }
    let secs: u64 = secs.parse().ok()?;
    let nanos: u32 = if frac.is_empty() {
        0
    } else {
        format!("{frac:0<9}").parse().ok()?
    };
    Some(Duration::new(secs, nanos))
}

/// Parses one log line; `Ok(None)` for a blank line.
pub fn parse_line(text: &str, line: usize) -> Result<Option<LogEntry>, LogError> {
    let t = text.trim();
    if t.is_empty() {
        return Ok(None);
    }
    let shape = || LogError::Shape {
        line,
        text: shorten(t),
    };
    let mut parts = t.split_whitespace();
    let (Some(time), Some(iface), Some(frame), None) =
        (parts.next(), parts.next(), parts.next(), parts.next())
    else {
        return Err(shape());
    };
    let time = time
        .strip_prefix('(')
        .and_then(|s| s.strip_suffix(')'))
        .ok_or_else(shape)?;
    let time = parse_time(time).ok_or_else(|| LogError::Time {
        line,
        text: time.to_string(),
    })?;
    let frame = parse_frame(frame).map_err(|source| LogError::Frame { line, source })?;
    Ok(Some(LogEntry {
        frame: TimedFrame { time, frame },
        iface: iface.to_string(),
    }))
}

/// Parses a whole log; the first bad line is the error.
pub fn parse_log(text: &str) -> Result<Vec<LogEntry>, LogError> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        if let Some(e) = parse_line(l, i + 1)? {
            out.push(e);
        }
    }
    Ok(out)
}

/// A candump log file that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum LogFileError {
    /// The file could not be read, or is not text.
    #[error(transparent)]
    File(#[from] shoulder_params::FileError),
    /// A line is not a candump -L line.
    #[error("{}: {source}", path.display())]
    Syntax {
        /// The file.
        path: std::path::PathBuf,
        /// The first bad line.
        source: LogError,
    },
    /// The file holds no frame.
    #[error("{}: no frames (an empty candump -L log)", path.display())]
    Empty {
        /// The file.
        path: std::path::PathBuf,
    },
}

/// Reads a candump log file: the whole file is checked before any frame is
/// used (a bad line anywhere is an error naming the file and the line, and
/// nothing is replayed or decoded), and a file without frames is an error.
pub fn read_log(path: &std::path::Path) -> Result<Vec<LogEntry>, LogFileError> {
    use shoulder_params::files;
    let text = files::read_text(path, "candump log", files::LOG_MAX_BYTES)?;
    let log = parse_log(&text).map_err(|source| LogFileError::Syntax {
        path: path.to_path_buf(),
        source,
    })?;
    if log.is_empty() {
        return Err(LogFileError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(log)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cansend_syntax() {
        let f = parse_frame("123#DEADBEEF").unwrap();
        assert_eq!(
            (f.raw_id(), f.data()),
            (0x123, &[0xDE, 0xAD, 0xBE, 0xEF][..])
        );
        assert_eq!(parse_frame("123#de.ad.be.ef").unwrap(), f);
        let e = parse_frame("1F334455#1122334455667788").unwrap();
        assert!(e.is_extended());
        assert_eq!(e.data().len(), 8);
        let r = parse_frame("123#R").unwrap();
        assert!(r.is_remote_frame() && r.dlc() == 0);
        let r = parse_frame("123#R3").unwrap();
        assert!(r.is_remote_frame() && r.dlc() == 3);
        assert_eq!(parse_frame("080#").unwrap().data(), &[] as &[u8]);
        for (bad, want) in [
            ("123", FrameSyntaxError::MissingHash),
            ("800#00", FrameSyntaxError::BadId("800".into())),
            ("12#00", FrameSyntaxError::BadId("12".into())),
            ("12G#00", FrameSyntaxError::BadId("12G".into())),
            ("123#ABC", FrameSyntaxError::BadData("ABC".into())),
            ("123#ZZ", FrameSyntaxError::BadData("ZZ".into())),
            ("123#112233445566778899", FrameSyntaxError::TooLong(9)),
            ("123#R9", FrameSyntaxError::BadRemote("R9".into())),
            ("123##1DEAD", FrameSyntaxError::Fd),
        ] {
            assert_eq!(parse_frame(bad), Err(want), "{bad}");
        }
    }

    #[test]
    fn log_lines_round_trip() {
        let text = "(1436509053.249713) vcan0 123#DEADBEEF\n\n(1436509053.250000) vcan0 080#11\n(0.000001) can1 1F334455#R2\n";
        let log = parse_log(text).unwrap();
        assert_eq!(log.len(), 3);
        assert_eq!(log[0].frame.time, Duration::new(1436509053, 249_713_000));
        assert_eq!(log[1].iface, "vcan0");
        let back: Vec<String> = log
            .iter()
            .map(|e| format_line(&e.frame, &e.iface))
            .collect();
        assert_eq!(back.join("\n"), text.replace("\n\n", "\n").trim_end());
    }

    #[test]
    fn log_errors_name_the_line() {
        let e = parse_log("(1.0) vcan0 123#00\n(x) vcan0 123#00\n").unwrap_err();
        assert_eq!(
            e,
            LogError::Time {
                line: 2,
                text: "x".into()
            }
        );
        assert!(e.to_string().starts_with("line 2:"));
        let e = parse_log("(1.0) vcan0\n").unwrap_err();
        assert!(matches!(e, LogError::Shape { line: 1, .. }));
        let e = parse_log("(1.0) vcan0 123#00 extra\n").unwrap_err();
        assert!(matches!(e, LogError::Shape { line: 1, .. }));
        let e = parse_log("\n\n(1.5) vcan0 9999#00\n").unwrap_err();
        assert!(matches!(e, LogError::Frame { line: 3, .. }), "{e}");
        let e = parse_log("1.5 vcan0 123#00\n").unwrap_err();
        assert!(matches!(e, LogError::Shape { line: 1, .. }));
    }
}
