//! A small, independent reader of can-utils' text formats: the `candump -L`
//! log line `(1700000000.123456) vcan0 123#DEADBEEF` and the `cansend` frame
//! syntax `123#DEADBEEF`. The tests use it as the truth to compare SocketCAN
//! traffic against, so it is written from the can-utils formats, not from the
//! project's own codec.

use std::fmt;

/// CAN identifier flags and masks, as in `linux/can.h`.
const EFF_FLAG: u32 = 0x8000_0000;
const RTR_FLAG: u32 = 0x4000_0000;
const ERR_FLAG: u32 = 0x2000_0000;
const EFF_MASK: u32 = 0x1FFF_FFFF;
const SFF_MASK: u32 = 0x0000_07FF;

/// One classic CAN frame, as plain data.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LogFrame {
    /// The identifier without flags (11 or 29 bits).
    pub id: u32,
    /// 29-bit identifier (written with 8 hex digits).
    pub extended: bool,
    /// Remote transmission request.
    pub remote: bool,
    /// Error frame (`id` then holds the error class bits).
    pub error: bool,
    /// Data length code (for remote frames the requested length).
    pub dlc: u8,
    /// Payload (empty for remote frames).
    pub data: Vec<u8>,
}

impl LogFrame {
    /// A data frame; `None` if the id does not fit or there are more than 8 bytes.
    pub fn data(id: u32, extended: bool, data: &[u8]) -> Option<Self> {
        let max = if extended { EFF_MASK } else { SFF_MASK };
        (id <= max && data.len() <= 8).then(|| LogFrame {
            id,
            extended,
            remote: false,
            error: false,
            dlc: data.len() as u8,
            data: data.to_vec(),
        })
    }

    /// A remote frame requesting `dlc` bytes.
    pub fn remote(id: u32, extended: bool, dlc: u8) -> Option<Self> {
        let max = if extended { EFF_MASK } else { SFF_MASK };
        (id <= max && dlc <= 8).then(|| LogFrame {
            id,
            extended,
            remote: true,
            error: false,
            dlc,
            data: Vec::new(),
        })
    }

    /// The identifier with the Linux flag bits (`can_id` of `struct can_frame`).
    pub fn raw_id(&self) -> u32 {
        let mut raw = self.id;
        if self.extended {
            raw |= EFF_FLAG;
        }
        if self.remote {
            raw |= RTR_FLAG;
        }
        if self.error {
            raw |= ERR_FLAG;
        }
        raw
    }

    /// Parse the `cansend` frame syntax: `123#11223344`, `1F334455#`,
    /// `123#R`, `123#R4`; data bytes may be separated by dots (`11.22`).
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        let (id_text, payload) = text
            .split_once('#')
            .ok_or_else(|| ParseError::new(text, "no '#' between id and data"))?;
        if !id_text.chars().all(|c| c.is_ascii_hexdigit()) || id_text.is_empty() {
            return Err(ParseError::new(text, "id is not hexadecimal"));
        }
        let raw = u32::from_str_radix(id_text, 16)
            .map_err(|_| ParseError::new(text, "id out of range"))?;
        let (id, extended, error) = match id_text.len() {
            3 if raw <= SFF_MASK => (raw, false, false),
            3 => return Err(ParseError::new(text, "11-bit id above 0x7FF")),
            8 if raw & ERR_FLAG != 0 => (raw & EFF_MASK, false, true),
            8 => (raw & EFF_MASK, true, false),
            _ => return Err(ParseError::new(text, "id must have 3 or 8 hex digits")),
        };
        if let Some(rest) = payload.strip_prefix('R') {
            let dlc = match rest {
                "" => 0,
                d if d.len() == 1 => d
                    .parse::<u8>()
                    .ok()
                    .filter(|&n| n <= 8)
                    .ok_or_else(|| ParseError::new(text, "remote length not 0..8"))?,
                _ => return Err(ParseError::new(text, "bad remote length")),
            };
            return Ok(LogFrame {
                id,
                extended,
                remote: true,
                error,
                dlc,
                data: Vec::new(),
            });
        }
        let hex: String = payload.chars().filter(|&c| c != '.').collect();
        if !hex.len().is_multiple_of(2) || !hex.chars().all(|c| c.is_ascii_hexdigit()) {
            return Err(ParseError::new(text, "data is not whole hex bytes"));
        }
        if hex.len() > 16 {
            return Err(ParseError::new(text, "more than 8 data bytes"));
        }
        let data: Vec<u8> = (0..hex.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&hex[i..i + 2], 16))
            .collect::<Result<_, _>>()
            .map_err(|_| ParseError::new(text, "data is not hex"))?;
        Ok(LogFrame {
            id,
            extended,
            remote: false,
            error,
            dlc: data.len() as u8,
            data,
        })
    }
}

impl fmt::Display for LogFrame {
    /// The `cansend` syntax, as candump `-L` writes it.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.error {
            write!(f, "{:08X}#", self.id | ERR_FLAG)?;
        } else if self.extended {
            write!(f, "{:08X}#", self.id)?;
        } else {
            write!(f, "{:03X}#", self.id)?;
        }
        if self.remote {
            if self.dlc > 0 {
                write!(f, "R{}", self.dlc)?;
            } else {
                write!(f, "R")?;
            }
        } else {
            for b in &self.data {
                write!(f, "{b:02X}")?;
            }
        }
        Ok(())
    }
}

/// One line of a `candump -L` log.
#[derive(Clone, Debug, PartialEq)]
pub struct LogRecord {
    /// Reception time in seconds since the epoch.
    pub time: f64,
    /// Interface name.
    pub iface: String,
    /// The frame.
    pub frame: LogFrame,
}

impl LogRecord {
    /// Parse one `(seconds.micros) iface frame` line.
    pub fn parse(line: &str) -> Result<Self, ParseError> {
        let mut parts = line.split_whitespace();
        let (Some(stamp), Some(iface), Some(frame), None) =
            (parts.next(), parts.next(), parts.next(), parts.next())
        else {
            return Err(ParseError::new(line, "expected '(time) iface frame'"));
        };
        let time = stamp
            .strip_prefix('(')
            .and_then(|s| s.strip_suffix(')'))
            .filter(|s| s.contains('.'))
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|t| t.is_finite() && *t >= 0.0)
            .ok_or_else(|| ParseError::new(line, "bad timestamp"))?;
        Ok(LogRecord {
            time,
            iface: iface.to_string(),
            frame: LogFrame::parse(frame)?,
        })
    }
}

/// A line or frame text that is not in can-utils syntax.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ParseError {
    /// The offending text.
    pub text: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

impl ParseError {
    fn new(text: &str, reason: &'static str) -> Self {
        ParseError {
            text: text.to_string(),
            reason,
        }
    }
}

impl fmt::Display for ParseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {:?}", self.reason, self.text)
    }
}

impl std::error::Error for ParseError {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_can_utils_examples() {
        // The examples of cansend's usage text.
        let f = LogFrame::parse("123#DEADBEEF").unwrap();
        assert_eq!((f.id, f.extended, f.remote), (0x123, false, false));
        assert_eq!(f.data, [0xDE, 0xAD, 0xBE, 0xEF]);
        let f = LogFrame::parse("5A1#11.2233.44556677.88").unwrap();
        assert_eq!(f.data, [0x11, 0x22, 0x33, 0x44, 0x55, 0x66, 0x77, 0x88]);
        let f = LogFrame::parse("5AA#").unwrap();
        assert!(f.data.is_empty() && f.dlc == 0);
        let f = LogFrame::parse("1F334455#1122334455667788").unwrap();
        assert_eq!((f.id, f.extended), (0x1F33_4455, true));
        let f = LogFrame::parse("123#R").unwrap();
        assert!(f.remote && f.dlc == 0);
        let f = LogFrame::parse("00000123#R3").unwrap();
        assert!(f.remote && f.extended && f.dlc == 3 && f.id == 0x123);
        let f = LogFrame::parse("20000004#0004000000000000").unwrap();
        assert!(f.error && f.id == 0x4);
    }

    #[test]
    fn rejects_malformed_frames() {
        for bad in [
            "",
            "123",
            "#11",
            "12#11",
            "1234#11",
            "800#11",
            "123#1",
            "123#GG",
            "123#112233445566778899",
            "123#R9",
            "123#Rx",
            "G23#11",
            "123456789#",
        ] {
            assert!(LogFrame::parse(bad).is_err(), "{bad:?} accepted");
        }
    }

    #[test]
    fn display_round_trips() {
        for text in [
            "123#DEADBEEF",
            "5AA#",
            "1F334455#1122334455667788",
            "123#R",
            "7FF#R8",
        ] {
            assert_eq!(LogFrame::parse(text).unwrap().to_string(), text);
        }
    }

    #[test]
    fn raw_id_carries_the_linux_flags() {
        assert_eq!(LogFrame::parse("123#").unwrap().raw_id(), 0x123);
        assert_eq!(LogFrame::parse("00000123#").unwrap().raw_id(), 0x8000_0123);
        assert_eq!(LogFrame::parse("123#R").unwrap().raw_id(), 0x4000_0123);
    }

    #[test]
    fn parses_log_lines() {
        let r = LogRecord::parse("(1702500000.123456) vcan0 123#0102").unwrap();
        assert_eq!(r.iface, "vcan0");
        assert!((r.time - 1_702_500_000.123_456).abs() < 1e-6);
        assert_eq!(r.frame.data, [1, 2]);
        for bad in [
            "",
            "vcan0 123#00",
            "(12) vcan0 123#00",
            "(1.5 vcan0 123#00",
            "(1.5) vcan0",
            "(1.5) vcan0 123#00 extra",
            "(nan.) vcan0 123#00",
        ] {
            assert!(LogRecord::parse(bad).is_err(), "{bad:?} accepted");
        }
    }
}
