//! Worst-case bus load of a periodic frame set.
//!
//! The length of a classic CAN data frame with `s` data bytes and
//! worst-case bit stuffing is (Davis, Burns, Bril, Lukkien, "Controller Area
//! Network (CAN) schedulability analysis: refuted, revisited and revised",
//! Real-Time Systems 35, 2007, eq. (1)):
//!
//! `C = g + 8 s + 13 + floor((g + 8 s - 1) / 4)` bits,
//!
//! with `g = 34` for 11-bit and `g = 54` for 29-bit identifiers. The 13
//! covers the CRC delimiter, ACK, end of frame and the 3-bit interframe
//! space, which are not stuffed.

/// Bits of a standard-id frame with `bytes` data bytes (0..=8), worst-case
/// stuffing, interframe space included.
pub const fn frame_bits_worst(bytes: u8) -> u32 {
    let g = 34u32;
    let s = if bytes > 8 { 8 } else { bytes } as u32;
    g + 8 * s + 13 + (g + 8 * s - 1) / 4
}

/// Bits of a standard-id frame without any stuff bit (the best case).
pub const fn frame_bits_unstuffed(bytes: u8) -> u32 {
    let s = if bytes > 8 { 8 } else { bytes } as u32;
    34 + 8 * s + 13
}

/// A frame sent periodically.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicFrame {
    /// Data bytes.
    pub bytes: u8,
    /// How many such frames per period.
    pub count: u32,
    /// The period in s.
    pub period_s: f64,
}

/// Worst-case load (fraction of the bit rate, 1.0 = 100 %) of `frames` at
/// `bitrate` bit/s.
pub fn worst_case_load(frames: &[PeriodicFrame], bitrate: f64) -> f64 {
    let bits_per_s: f64 = frames
        .iter()
        .map(|f| frame_bits_worst(f.bytes) as f64 * f.count as f64 / f.period_s)
        .sum();
    bits_per_s / bitrate
}

/// The cyclic frames of this layout at control rate `rate_hz`: SYNC (1 byte),
/// the setpoint RPDO (8 bytes), `drives` feedback TPDOs (6 bytes), and the
/// heartbeats of the drives and the master every `heartbeat_ms` (0: none).
pub fn layout_frames(rate_hz: f64, drives: u32, heartbeat_ms: u16) -> [PeriodicFrame; 4] {
    let t = 1.0 / rate_hz;
    let hb_period = if heartbeat_ms == 0 {
        f64::INFINITY
    } else {
        heartbeat_ms as f64 / 1000.0
    };
    [
        PeriodicFrame {
            bytes: 1,
            count: 1,
            period_s: t,
        },
        PeriodicFrame {
            bytes: super::pdo::SETPOINTS_LEN,
            count: 1,
            period_s: t,
        },
        PeriodicFrame {
            bytes: super::pdo::FEEDBACK_LEN,
            count: drives,
            period_s: t,
        },
        PeriodicFrame {
            bytes: 1,
            count: drives + 1,
            period_s: hb_period,
        },
    ]
}

/// The naive layout of DESIGN.md §4: a SYNC without data, an 8-byte
/// command and an 8-byte feedback frame per drive.
pub fn naive_frames(rate_hz: f64, drives: u32) -> [PeriodicFrame; 2] {
    let t = 1.0 / rate_hz;
    [
        PeriodicFrame {
            bytes: 0,
            count: 1,
            period_s: t,
        },
        PeriodicFrame {
            bytes: 8,
            count: 2 * drives,
            period_s: t,
        },
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Counts the bits of a frame field by field (SOF, 11-bit id, RTR, IDE,
    /// r0, 4-bit DLC, data, 15-bit CRC = 34 + 8s stuffable bits; worst case
    /// one stuff bit per 4 after the first; CRC delimiter, ACK slot and
    /// delimiter, 7-bit EOF, 3-bit IFS = 13 unstuffed).
    fn by_fields(s: u32) -> u32 {
        let stuffable = 1 + 11 + 1 + 1 + 1 + 4 + 8 * s + 15;
        let stuff = (stuffable - 1) / 4;
        stuffable + stuff + 1 + 1 + 1 + 7 + 3
    }

    #[test]
    fn frame_lengths_match_the_field_count() {
        for s in 0..=8u8 {
            assert_eq!(frame_bits_worst(s), by_fields(s as u32), "s = {s}");
        }
        // Davis et al. 2007: 135 bits for 8 bytes with 11-bit ids.
        assert_eq!(frame_bits_worst(8), 135);
        assert_eq!(frame_bits_unstuffed(8), 111);
    }

    #[test]
    fn default_layout_fits_and_naive_does_not() {
        let load = worst_case_load(&layout_frames(1000.0, 4, 0), 1e6);
        // 65 + 135 + 4 * 115 = 660 bits per ms.
        assert!((load - 0.660).abs() < 1e-12, "{load}");
        let with_hb = worst_case_load(&layout_frames(1000.0, 4, 100), 1e6);
        assert!((with_hb - (0.660 + 5.0 * 65.0 / 100_000.0)).abs() < 1e-12);
        let naive = worst_case_load(&naive_frames(1000.0, 4), 1e6);
        // 55 + 8 * 135 = 1135 bits per ms.
        assert!((naive - 1.135).abs() < 1e-12, "{naive}");
    }
}
