//! SYNC (`0x080`) with the 1-byte counter of CiA 301 §7.2.5.
//!
//! The counter runs 1, 2, ..., [`SyncCounter::overflow`], 1, ... (the
//! overflow value is 2..=240, object `0x1019`; the default here is 240).

use super::cob_id::SYNC;
use super::{data_frame, exact_data, DecodeError, EncodeError, Signal};

/// Largest overflow value CiA 301 allows.
pub const MAX_OVERFLOW: u8 = 240;

/// A SYNC frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sync {
    /// The counter, 1..=240.
    pub counter: u8,
}

impl Sync {
    /// The frame (1 byte).
    pub fn encode<F: embedded_can::Frame>(&self) -> Result<F, EncodeError> {
        if self.counter == 0 || self.counter > MAX_OVERFLOW {
            return Err(EncodeError::OutOfRange {
                signal: Signal::SyncCounter,
            });
        }
        data_frame(SYNC, &[self.counter])
    }

    /// Decodes a SYNC frame: 1 byte, counter 1..=240.
    pub fn decode<F: embedded_can::Frame>(frame: &F) -> Result<Self, DecodeError> {
        let d = exact_data(frame, 1)?;
        if d[0] == 0 || d[0] > MAX_OVERFLOW {
            return Err(DecodeError::out_of_range(Signal::SyncCounter, d[0] as i32));
        }
        Ok(Sync { counter: d[0] })
    }
}

/// The producer's counter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SyncCounter {
    next: u8,
    overflow: u8,
}

impl Default for SyncCounter {
    fn default() -> Self {
        SyncCounter {
            next: 1,
            overflow: MAX_OVERFLOW,
        }
    }
}

impl SyncCounter {
    /// A counter with overflow value `overflow` (clamped to 2..=240).
    pub fn new(overflow: u8) -> Self {
        SyncCounter {
            next: 1,
            overflow: overflow.clamp(2, MAX_OVERFLOW),
        }
    }

    /// The overflow value.
    pub fn overflow(&self) -> u8 {
        self.overflow
    }

    /// The next SYNC and advances the counter.
    pub fn next_sync(&mut self) -> Sync {
        let counter = self.next;
        self.next = if counter >= self.overflow {
            1
        } else {
            counter + 1
        };
        Sync { counter }
    }

    /// The counter that follows `counter` with this overflow value.
    pub fn successor(&self, counter: u8) -> u8 {
        if counter >= self.overflow {
            1
        } else {
            counter + 1
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CanFrame;

    #[test]
    fn counter_wraps_after_overflow_to_one() {
        let mut c = SyncCounter::default();
        let seq: std::vec::Vec<u8> = (0..482).map(|_| c.next_sync().counter).collect();
        assert_eq!(seq[0], 1);
        assert_eq!(seq[239], 240);
        assert_eq!(seq[240], 1);
        assert_eq!(seq[481], 2);
        assert!(seq.iter().all(|&v| (1..=240).contains(&v)));
        let mut c = SyncCounter::new(3);
        let seq: std::vec::Vec<u8> = (0..7).map(|_| c.next_sync().counter).collect();
        assert_eq!(seq, [1, 2, 3, 1, 2, 3, 1]);
    }

    #[test]
    fn zero_and_241_are_out_of_range() {
        for bad in [0u8, 241, 255] {
            let f = CanFrame::standard(0x80, &[bad]).unwrap();
            assert_eq!(
                Sync::decode(&f),
                Err(DecodeError::out_of_range(Signal::SyncCounter, bad as i32))
            );
            assert!(Sync { counter: bad }.encode::<CanFrame>().is_err());
        }
        let f = CanFrame::standard(0x80, &[]).unwrap();
        assert!(Sync::decode(&f).unwrap_err().is_malformed());
    }
}
