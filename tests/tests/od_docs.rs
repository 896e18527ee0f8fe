//! The object dictionary table of `canopen/src/od.rs` is the one source:
//! the table in `docs/can.md` and `can/shoulder.dbc` must agree with it.
//!
//! The docs table is parsed from the Markdown (the section "Object
//! dictionary of a drive"), row by row in the table's order, every column
//! but the free-text *meaning*; numbers may be written in decimal or `0x`
//! hex. The DBC is parsed with `can-dbc`: the PDO signals' factors and
//! units are the scale objects' (`0x2001`), the force range is the force
//! limit's (`0x2000`), and SDO signals multiplexed by object (none in the
//! DBC today; a DBC written here checks the checker) are entries of the
//! table with its size, signedness, scale and access.

use can_dbc::{Dbc, MultiplexIndicator, Signal, ValueType};
use shoulder_canopen::cob_id::CobId;
use shoulder_canopen::od::{self, OdDefault, OdEntry, OdError, Range, Scale};
use shoulder_tests::dbc::SignalRange;
use std::collections::HashMap;

const DOCS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/can.md");
const HEADING: &str = "### Object dictionary of a drive";

fn docs() -> String {
    std::fs::read_to_string(DOCS).unwrap_or_else(|e| panic!("{DOCS}: {e}"))
}

/// A Markdown table row: its cells by column name, and its line number.
struct Row {
    line: usize,
    cells: HashMap<String, String>,
}

impl Row {
    fn cell(&self, column: &str) -> &str {
        self.cells
            .get(column)
            .unwrap_or_else(|| panic!("docs/can.md:{}: no column `{column}`", self.line))
    }
}

/// The cells of a table line, `\|` read as `|`, surrounding backticks and
/// blanks removed.
fn cells(line: &str) -> Vec<String> {
    let inner = line.trim().trim_start_matches('|');
    let mut out = Vec::new();
    let mut cell = String::new();
    let mut chars = inner.chars().peekable();
    while let Some(c) = chars.next() {
        match c {
            '\\' if chars.peek() == Some(&'|') => {
                cell.push('|');
                chars.next();
            }
            '|' => out.push(std::mem::take(&mut cell)),
            c => cell.push(c),
        }
    }
    if !cell.trim().is_empty() {
        out.push(cell);
    }
    out.into_iter()
        .map(|c| {
            let c = c.trim();
            c.strip_prefix('`')
                .and_then(|c| c.strip_suffix('`'))
                .unwrap_or(c)
                .to_string()
        })
        .collect()
}

/// The rows of the first table after the dictionary's heading.
fn dictionary_rows(text: &str) -> Vec<Row> {
    let lines: Vec<&str> = text.lines().collect();
    let start = lines
        .iter()
        .position(|l| l.starts_with(HEADING))
        .unwrap_or_else(|| panic!("docs/can.md has no heading `{HEADING}`"));
    let first = start
        + lines[start..]
            .iter()
            .position(|l| l.starts_with('|'))
            .expect("a table after the heading");
    let header = cells(lines[first]);
    assert!(
        cells(lines[first + 1]).iter().all(|c| c.starts_with("---")),
        "docs/can.md:{}: the separator line",
        first + 2
    );
    let mut rows = Vec::new();
    for (i, line) in lines.iter().enumerate().skip(first + 2) {
        if !line.starts_with('|') {
            break;
        }
        let c = cells(line);
        assert_eq!(c.len(), header.len(), "docs/can.md:{}: cells", i + 1);
        rows.push(Row {
            line: i + 1,
            cells: header.iter().cloned().zip(c).collect(),
        });
    }
    rows
}

fn int(s: &str) -> Option<i64> {
    match s.strip_prefix("0x") {
        Some(hex) => i64::from_str_radix(hex, 16).ok(),
        None => s.parse().ok(),
    }
}

fn parse_default(s: &str) -> Option<OdDefault> {
    // `$NODEID=n ? own : other`.
    if let Some(rest) = s.strip_prefix("$NODEID=") {
        let (n, rest) = rest.split_once(" ? ")?;
        let (own, other) = rest.split_once(" : ")?;
        return Some(OdDefault::NodeSelect {
            node: int(n)?.try_into().ok()?,
            own: int(own)?,
            other: int(other)?,
        });
    }
    if let Some(n) = s.strip_prefix("$NODEID+") {
        return int(n).map(OdDefault::NodeIdPlus);
    }
    if let Some(text) = s.strip_prefix('"').and_then(|s| s.strip_suffix('"')) {
        // Only a string the table has can compare equal (it is `'static`).
        return od::entries().find_map(|e| match e.default {
            OdDefault::Str(t) if t == text => Some(e.default),
            _ => None,
        });
    }
    int(s).map(OdDefault::Value)
}

fn parse_range(s: &str) -> Option<Option<Range>> {
    if s.is_empty() {
        return Some(None);
    }
    let (a, b) = s.split_once("..")?;
    Some(Some(Range {
        min: int(a)?,
        max: int(b)?,
    }))
}

/// The unit cell of a scale: `ms`, `0.1 N`, `1/3 s`.
fn render_scale(s: &Option<Scale>) -> String {
    let Some(s) = s else {
        return String::new();
    };
    match (s.num, s.den) {
        (1, 1) => s.unit.to_string(),
        (n, 1) => format!("{n} {}", s.unit),
        (1, d)
            if d.to_string()
                .strip_prefix('1')
                .is_some_and(|z| z.bytes().all(|c| c == b'0')) =>
        {
            format!("0.{}1 {}", "0".repeat(d.to_string().len() - 2), s.unit)
        }
        (n, d) => format!("{n}/{d} {}", s.unit),
    }
}

/// The value of a scale as a float (for the DBC's factors).
fn factor(s: &Option<Scale>) -> f64 {
    s.map_or(1.0, |s| s.num as f64 / s.den as f64)
}

/// The differences between a docs row and a table entry.
fn row_differences(row: &Row, e: &OdEntry) -> Vec<String> {
    let mut out = Vec::new();
    let object = format!("0x{:04X}:{:02X}", e.index, e.sub);
    let mut differ = |column: &str, want: String| {
        out.push(format!(
            "docs/can.md:{}: {column} is `{}`, od.rs has `{want}` ({object} {})",
            row.line,
            row.cell(column),
            e.name
        ))
    };
    if row.cell("object") != object {
        differ("object", object.clone());
    }
    if row.cell("name") != e.name {
        differ("name", e.name.to_string());
    }
    if row.cell("type") != e.data_type.name() {
        differ("type", e.data_type.name().to_string());
    }
    if row.cell("access") != e.access.name() {
        differ("access", e.access.name().to_string());
    }
    if parse_default(row.cell("default")) != Some(e.default) {
        differ("default", format!("{:?}", e.default));
    }
    if parse_range(row.cell("range")) != Some(e.range) {
        differ("range", format!("{:?}", e.range));
    }
    let pdo = if e.pdo_mappable { "yes" } else { "no" };
    if row.cell("PDO") != pdo {
        differ("PDO", pdo.to_string());
    }
    if row.cell("unit") != render_scale(&e.scale) {
        differ("unit", render_scale(&e.scale));
    }
    out
}

#[test]
fn the_docs_table_is_the_const_table() {
    let text = docs();
    let rows = dictionary_rows(&text);
    let entries: Vec<&OdEntry> = od::entries().collect();
    let mut errors: Vec<String> = rows
        .iter()
        .zip(&entries)
        .flat_map(|(row, e)| row_differences(row, e))
        .collect();
    if rows.len() != entries.len() {
        errors.push(format!(
            "docs/can.md has {} rows, od.rs {} entries",
            rows.len(),
            entries.len()
        ));
    }
    assert!(errors.is_empty(), "\n{}", errors.join("\n"));
    // The abort codes the section names are the dictionary's.
    let section = &text[text.find(HEADING).unwrap()..];
    let section = &section[..section.find("\n## ").unwrap_or(section.len())];
    for e in [
        OdError::NoObject,
        OdError::NoSubIndex,
        OdError::ReadOnly,
        OdError::WriteOnly,
        OdError::LengthMismatch,
        OdError::ValueTooHigh,
        OdError::ValueTooLow,
    ] {
        for code in [e.abort_code(), e.detailed_abort_code()] {
            assert!(
                section.contains(&format!("`0x{code:08X}`")),
                "docs/can.md does not name {code:#010X} ({e:?})"
            );
        }
    }
}

/// The checker finds a difference in a row, so the test above is not
/// vacuous.
#[test]
fn a_wrong_docs_row_is_reported() {
    let text = "### Object dictionary of a drive\n\n\
        | object | name | type | access | default | range | PDO | unit | meaning |\n\
        |---|---|---|---|---|---|---|---|---|\n\
        | `0x2000:00` | Force limit | u16 | rw | `0x2EE0` | 0..20000 | no | 0.1 N | a \\| b |\n\
        | `0x2000:00` | Force limit | u16 | ro | 12000 | 0..20001 | yes | N | |\n";
    let rows = dictionary_rows(text);
    assert_eq!(rows.len(), 2);
    assert_eq!(rows[0].cell("meaning"), "a | b");
    assert!(row_differences(&rows[0], &od::FORCE_LIMIT).is_empty());
    let diff = row_differences(&rows[1], &od::FORCE_LIMIT);
    assert_eq!(diff.len(), 4, "{diff:#?}");
    assert!(
        diff[0].starts_with("docs/can.md:6: access is `ro`"),
        "{diff:#?}"
    );
    assert_eq!(render_scale(&od::HEARTBEAT_PERIOD.scale), "ms");
    let scale = |num, den| {
        render_scale(&Some(Scale {
            num,
            den,
            unit: "N",
        }))
    };
    assert_eq!(
        [scale(1, 10), scale(1, 1000), scale(1, 11), scale(5, 1)],
        ["0.1 N", "0.001 N", "1/11 N", "5 N"]
    );
    assert_eq!(parse_default("$NODEID+1000"), Some(od::SERIAL.default));
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

#[test]
fn the_pdo_signals_have_the_scale_objects_factors_and_the_force_limits_range() {
    let dbc = shoulder_tests::dbc::load();
    // 0x2001: mN and nm per bit.
    assert_eq!(
        (
            od::FORCE_SCALE.scale.map(|s| s.unit),
            od::POSITION_SCALE.scale.map(|s| s.unit)
        ),
        (Some("mN"), Some("nm"))
    );
    let force = od::FORCE_SCALE.const_default() as f64 / 1e3;
    let position = od::POSITION_SCALE.const_default() as f64 / 1e9;
    // 0x2000 counts in the force signals' unit, up to their range.
    let limit = od::FORCE_LIMIT.scale.unwrap();
    assert_eq!(limit.unit, "N");
    assert!(close(factor(&od::FORCE_LIMIT.scale), force));
    let (_, limit_max) = od::FORCE_LIMIT.limits().unwrap();
    let mut checked = 0;
    for m in &dbc.messages {
        for s in &m.signals {
            let name = s.name.trim_end_matches(|c: char| c.is_ascii_digit());
            let (f, unit) = match name {
                "Force" | "LoadForce" => {
                    assert!(close(s.max_value(), limit_max as f64 * force), "{}", s.name);
                    assert!(
                        close(s.min_value(), -(limit_max as f64) * force),
                        "{}",
                        s.name
                    );
                    (force, "N")
                }
                "Position" => (position, "m"),
                _ => continue,
            };
            assert!(close(s.factor, f), "{}: {} vs {f}", s.name, s.factor);
            assert_eq!((s.offset, s.unit.as_str()), (0.0, unit), "{}", s.name);
            checked += 1;
        }
    }
    assert_eq!(checked, 12, "Force1..4, LoadForce1..4, Position1..4");
}

/// Checks the SDO messages' signals multiplexed by object (multiplexor: the
/// 24 bits of index and sub-index, value `index | sub << 16`) against the
/// table; returns how many there are.
fn check_sdo_multiplexing(dbc: &Dbc) -> Result<usize, Vec<String>> {
    let mut errors = Vec::new();
    let mut checked = 0;
    for m in &dbc.messages {
        let can_dbc::MessageId::Standard(id) = m.id else {
            continue;
        };
        let request = match CobId::classify(id) {
            Ok(CobId::SdoRequest(_)) => true,
            Ok(CobId::SdoResponse(_)) => false,
            _ => continue,
        };
        let mux: Vec<&Signal> = m
            .signals
            .iter()
            .filter(|s| s.multiplexer_indicator == MultiplexIndicator::Multiplexor)
            .collect();
        for s in &m.signals {
            let MultiplexIndicator::MultiplexedSignal(v) = s.multiplexer_indicator else {
                continue;
            };
            checked += 1;
            let mut err = |what: String| errors.push(format!("{}.{}: {what}", m.name, s.name));
            match mux.as_slice() {
                [x] if (x.start_bit, x.size) == (8, 24) => {}
                _ => err("the multiplexor is not bits 8..31 (index, sub-index)".into()),
            }
            let (index, sub) = ((v & 0xFFFF) as u16, (v >> 16) as u8);
            let e = match od::find(index, sub) {
                Ok(e) if v >> 24 == 0 => e,
                _ => {
                    err(format!(
                        "multiplexor value {v:#X}: no entry {index:#06X}:{sub:02X}"
                    ));
                    continue;
                }
            };
            if request && !e.access.writable() {
                err(format!(
                    "{} is {} but in a request",
                    e.name,
                    e.access.name()
                ));
            }
            if !request && !e.access.readable() {
                err(format!("{} is write-only but in a response", e.name));
            }
            let size = e.data_type.size().unwrap_or(0) as u64;
            if (s.start_bit, s.size) != (32, 8 * size) {
                err(format!(
                    "bits {}+{}, {} has {size} bytes",
                    s.start_bit, s.size, e.name
                ));
            }
            let signed = s.value_type == ValueType::Signed;
            if signed != e.data_type.is_signed() {
                err(format!("signedness, {} is {}", e.name, e.data_type.name()));
            }
            let unit = e.scale.map_or("", |u| u.unit);
            if !close(s.factor, factor(&e.scale)) || s.offset != 0.0 || s.unit != unit {
                err(format!(
                    "factor {} {}, {} has {unit:?}",
                    s.factor, s.unit, e.name
                ));
            }
            if let Some((min, max)) = e.limits() {
                let f = factor(&e.scale);
                if !close(s.min_value(), min as f64 * f) || !close(s.max_value(), max as f64 * f) {
                    err(format!(
                        "range [{}|{}], {} has {min}..{max}",
                        s.min_value(),
                        s.max_value(),
                        e.name
                    ));
                }
            }
        }
    }
    if errors.is_empty() {
        Ok(checked)
    } else {
        Err(errors)
    }
}

#[test]
fn sdo_signals_multiplexed_by_object_are_table_entries() {
    // The shipped DBC has none (one 32-bit data signal per SDO frame).
    assert_eq!(check_sdo_multiplexing(&shoulder_tests::dbc::load()), Ok(0));
    // The checker, on a DBC that has them.
    let dbc = |signals: &str| {
        let text = format!(
            "VERSION \"\"\n\nNS_ :\n\nBS_:\n\nBU_: Master Drive1\n\n\
             BO_ 1537 SDO_Request_1: 8 Master\n \
             SG_ SDO1_Object M : 8|24@1+ (1,0) [0|16777215] \"\" Drive1\n{signals}\n"
        );
        Dbc::try_from(text.as_str()).unwrap_or_else(|e| panic!("{e:?}"))
    };
    let good = dbc(
        " SG_ SDO1_ForceLimit m8192 : 32|16@1+ (0.1,0) [0|2000] \"N\" Drive1\n \
         SG_ SDO1_HeartbeatPeriod m4119 : 32|16@1+ (1,0) [0|65535] \"ms\" Drive1\n \
         SG_ SDO1_Consumer m69654 : 32|32@1+ (1,0) [65536|8388607] \"\" Drive1",
    );
    assert_eq!(check_sdo_multiplexing(&good), Ok(3));
    let bad = dbc(
        " SG_ SDO1_ForceLimit m8192 : 32|16@1- (1,0) [0|2000] \"N\" Drive1\n \
         SG_ SDO1_DeviceType m4096 : 32|32@1+ (1,0) [0|4294967295] \"\" Drive1\n \
         SG_ SDO1_Nothing m24576 : 32|8@1+ (1,0) [0|255] \"\" Drive1",
    );
    let errors = check_sdo_multiplexing(&bad).unwrap_err();
    assert_eq!(errors.len(), 4, "{errors:#?}");
}
