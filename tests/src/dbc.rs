//! A generic DBC signal decoder over the `can-dbc` parse of
//! `can/shoulder.dbc`, written from the DBC semantics (little-endian bit
//! fields, two's complement, `physical = raw * factor + offset`, the
//! `[min|max]` range of each signal), independent of the core's codec. The
//! DBC test (`tests/dbc.rs`) checks it against the codec; the vcan test
//! decodes candump's log with it.

use can_dbc::{ByteOrder, Dbc, Message, MessageId, NumericValue, Signal, ValueType};

/// The project's DBC file, parsed.
pub fn load() -> Dbc {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../can/shoulder.dbc");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    Dbc::try_from(text.as_str()).unwrap_or_else(|e| panic!("{path} does not parse: {e:?}"))
}

/// The message of the DBC with standard identifier `id`.
pub fn message(dbc: &Dbc, id: u16) -> Option<&Message> {
    dbc.messages
        .iter()
        .find(|m| m.id == MessageId::Standard(id))
}

/// A number of the DBC as written (can-dbc keeps integer and float literals
/// apart), as a float.
pub fn number(v: NumericValue) -> f64 {
    match v {
        NumericValue::Uint(u) => u as f64,
        NumericValue::Int(i) => i as f64,
        NumericValue::Double(d) => d,
    }
}

/// The physical `[min|max]` range of a signal as floats.
pub trait SignalRange {
    /// The lower end, `min`.
    fn min_value(&self) -> f64;
    /// The upper end, `max`.
    fn max_value(&self) -> f64;
}

impl SignalRange for Signal {
    fn min_value(&self) -> f64 {
        number(self.min)
    }
    fn max_value(&self) -> f64 {
        number(self.max)
    }
}

/// The raw value of a DBC signal in `data` (little-endian bit numbering).
pub fn unpack_raw(s: &Signal, data: &[u8]) -> i64 {
    assert_eq!(s.byte_order, ByteOrder::LittleEndian, "{}", s.name);
    let mut buf = [0u8; 8];
    buf[..data.len()].copy_from_slice(data);
    let word = u64::from_le_bytes(buf);
    let mask = if s.size == 64 {
        u64::MAX
    } else {
        (1u64 << s.size) - 1
    };
    let v = (word >> s.start_bit) & mask;
    match s.value_type {
        ValueType::Unsigned => v as i64,
        ValueType::Signed => {
            let sign = 1u64 << (s.size - 1);
            ((v ^ sign) as i64) - sign as i64
        }
    }
}

/// The physical value of a DBC signal in `data`.
pub fn unpack(s: &Signal, data: &[u8]) -> f64 {
    unpack_raw(s, data) as f64 * s.factor + s.offset
}

/// A frame decoded through the DBC: the message name and every signal's
/// physical value.
#[derive(Debug, Clone, PartialEq)]
pub struct Decoded {
    /// Message name (`SYNC`, `Feedback_1`, ...).
    pub name: String,
    /// `(signal, value)` in the DBC's order.
    pub signals: Vec<(String, f64)>,
}

impl Decoded {
    /// The value of signal `name`, if the message has it.
    pub fn get(&self, name: &str) -> Option<f64> {
        self.signals
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, v)| *v)
    }
}

/// Decodes a standard data frame: an error unless the DBC has a message
/// with this identifier and length and every signal lies in its range.
pub fn decode(dbc: &Dbc, id: u32, extended: bool, data: &[u8]) -> Result<Decoded, String> {
    if extended || id > 0x7FF {
        return Err(format!("0x{id:X}: not a standard identifier"));
    }
    let m = message(dbc, id as u16).ok_or_else(|| format!("0x{id:03X}: not in the DBC"))?;
    if data.len() as u64 != m.size {
        return Err(format!(
            "{} (0x{id:03X}): {} bytes, the DBC says {}",
            m.name,
            data.len(),
            m.size
        ));
    }
    let mut signals = Vec::with_capacity(m.signals.len());
    for s in &m.signals {
        let v = unpack(s, data);
        // Ranges in the DBC are physical and written with a few decimals.
        let tol = s.factor.abs() * 1e-6;
        if v < s.min_value() - tol || v > s.max_value() + tol {
            return Err(format!(
                "{}.{} = {v} outside [{}, {}]",
                m.name, s.name, s.min, s.max
            ));
        }
        signals.push((s.name.clone(), v));
    }
    Ok(Decoded {
        name: m.name.clone(),
        signals,
    })
}
