//! The SDO abort codes of CiA 301 (v4.2.0, §7.2.4.3.17, table 22) with
//! their meaning, for tools that report an abort (`host sdo`, `host scan`).
//!
//! The texts follow the specification's wording, shortened where it
//! repeats itself. The constants the protocol code uses are in
//! [`crate::sdo::abort`]; every one of them is in this table (a unit test
//! checks it).

/// Every abort code of CiA 301 table 22 and its meaning, sorted by code.
pub const TABLE: &[(u32, &str)] = &[
    (0x0503_0000, "toggle bit not alternated"),
    (0x0504_0000, "SDO protocol timed out"),
    (
        0x0504_0001,
        "client/server command specifier not valid or unknown",
    ),
    (0x0504_0002, "invalid block size (block mode only)"),
    (0x0504_0003, "invalid sequence number (block mode only)"),
    (0x0504_0004, "CRC error (block mode only)"),
    (0x0504_0005, "out of memory"),
    (0x0601_0000, "unsupported access to an object"),
    (0x0601_0001, "attempt to read a write only object"),
    (0x0601_0002, "attempt to write a read only object"),
    (0x0602_0000, "object does not exist in the object dictionary"),
    (0x0604_0041, "object cannot be mapped to the PDO"),
    (
        0x0604_0042,
        "the number and length of the objects to be mapped would exceed the PDO length",
    ),
    (0x0604_0043, "general parameter incompatibility reason"),
    (0x0604_0047, "general internal incompatibility in the device"),
    (0x0606_0000, "access failed due to a hardware error"),
    (
        0x0607_0010,
        "data type does not match, length of service parameter does not match",
    ),
    (
        0x0607_0012,
        "data type does not match, length of service parameter too high",
    ),
    (
        0x0607_0013,
        "data type does not match, length of service parameter too low",
    ),
    (0x0609_0011, "sub-index does not exist"),
    (0x0609_0030, "invalid value for parameter (download only)"),
    (
        0x0609_0031,
        "value of parameter written too high (download only)",
    ),
    (
        0x0609_0032,
        "value of parameter written too low (download only)",
    ),
    (0x0609_0036, "maximum value is less than minimum value"),
    (0x060A_0023, "resource not available: SDO connection"),
    (0x0800_0000, "general error"),
    (
        0x0800_0020,
        "data cannot be transferred or stored to the application",
    ),
    (
        0x0800_0021,
        "data cannot be transferred or stored to the application because of local control",
    ),
    (
        0x0800_0022,
        "data cannot be transferred or stored to the application because of the present device state",
    ),
    (
        0x0800_0023,
        "object dictionary dynamic generation failed or no object dictionary is present",
    ),
    (0x0800_0024, "no data available"),
];

/// The CiA 301 meaning of an abort code; `None` for a code the table does
/// not have (a manufacturer's own or a wrong one).
pub fn meaning(code: u32) -> Option<&'static str> {
    TABLE
        .binary_search_by_key(&code, |&(c, _)| c)
        .ok()
        .map(|i| TABLE[i].1)
}

/// [`meaning`], or a text saying the code is not one of CiA 301's.
pub fn meaning_or_unknown(code: u32) -> &'static str {
    meaning(code).unwrap_or("not a CiA 301 abort code")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sdo::abort;

    #[test]
    fn the_table_is_sorted_without_duplicates() {
        assert_eq!(TABLE.len(), 31);
        for w in TABLE.windows(2) {
            assert!(w[0].0 < w[1].0, "{:08X} before {:08X}", w[0].0, w[1].0);
        }
    }

    #[test]
    fn every_code_the_protocol_uses_has_its_meaning() {
        for code in [
            abort::TOGGLE,
            abort::TIMEOUT,
            abort::BAD_COMMAND,
            abort::OUT_OF_MEMORY,
            abort::WRITE_ONLY,
            abort::READ_ONLY,
            abort::NO_OBJECT,
            abort::LENGTH_MISMATCH,
            abort::LENGTH_TOO_HIGH,
            abort::LENGTH_TOO_LOW,
            abort::NO_SUBINDEX,
            abort::VALUE_RANGE,
            abort::VALUE_TOO_HIGH,
            abort::VALUE_TOO_LOW,
            abort::GENERAL,
            abort::DEVICE_STATE,
        ] {
            assert!(meaning(code).is_some(), "{code:08X}");
        }
        // Spot checks against the specification's table, typed from it.
        assert_eq!(
            meaning(0x0602_0000),
            Some("object does not exist in the object dictionary")
        );
        assert_eq!(
            meaning(0x0601_0002),
            Some("attempt to write a read only object")
        );
        assert_eq!(meaning(0x0504_0000), Some("SDO protocol timed out"));
        assert_eq!(meaning(0x0609_0011), Some("sub-index does not exist"));
        assert_eq!(meaning(0x0000_0000), None);
        assert_eq!(meaning(0x0602_0001), None);
        assert_eq!(meaning_or_unknown(0x1234_5678), "not a CiA 301 abort code");
    }
}
