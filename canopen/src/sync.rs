//! SYNC (`0x080`, CiA 301 §7.2.5): without data (the CiA 301 default,
//! object `0x1019` = 0) or with the 1-byte counter.
//!
//! The counter runs 1, 2, ..., [`SyncCounter::overflow`], 1, ... (the
//! overflow value is 2..=240, object `0x1019`; the master's default here is
//! 240). A SYNC without counter is [`Sync::NO_COUNTER`] (counter 0, a value
//! the counter never takes): an empty frame, which the drives accept as
//! well as the 1-byte form and answer with counter echo 0.

use super::cob_id::SYNC;
use super::{data_frame, exact_data, standard_id, DecodeError, EncodeError, Signal};

/// Largest overflow value CiA 301 allows.
pub const MAX_OVERFLOW: u8 = 240;

/// A SYNC frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Sync {
    /// The counter, 1..=240; 0 for a SYNC without counter (no data).
    pub counter: u8,
}

impl Sync {
    /// The SYNC without counter: an empty frame.
    pub const NO_COUNTER: Sync = Sync { counter: 0 };

    /// `true` for the 1-byte form.
    pub const fn has_counter(&self) -> bool {
        self.counter != 0
    }

    /// The frame: no data for [`Sync::NO_COUNTER`], else 1 byte (the
    /// counter, 1..=240; greater values are refused).
    pub fn encode<F: embedded_can::Frame>(&self) -> Result<F, EncodeError> {
        if self.counter > MAX_OVERFLOW {
            return Err(EncodeError::OutOfRange {
                signal: Signal::SyncCounter,
            });
        }
        if self.counter == 0 {
            return data_frame(SYNC, &[]);
        }
        data_frame(SYNC, &[self.counter])
    }

    /// Decodes a SYNC frame: no data ([`Sync::NO_COUNTER`]) or 1 byte with
    /// counter 1..=240. A counter 0 or above 240, or 2..=8 bytes, is
    /// malformed.
    pub fn decode<F: embedded_can::Frame>(frame: &F) -> Result<Self, DecodeError> {
        if !frame.is_remote_frame() && frame.data().is_empty() {
            standard_id(frame)?;
            return Ok(Sync::NO_COUNTER);
        }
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
    use embedded_can::Frame;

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
        }
        for bad in [241u8, 255] {
            assert!(Sync { counter: bad }.encode::<CanFrame>().is_err());
        }
        for len in 2..=8 {
            let f = CanFrame::standard(0x80, &[1; 8][..len]).unwrap();
            assert!(Sync::decode(&f).unwrap_err().is_malformed(), "{len} bytes");
        }
    }

    /// CiA 301 §7.2.5.2: the default SYNC (overflow value 0) has no data;
    /// with an overflow value it carries the counter in byte 0.
    #[test]
    fn sync_without_counter_is_the_empty_frame() {
        let f = CanFrame::standard(0x80, &[]).unwrap();
        assert_eq!(Sync::decode(&f), Ok(Sync::NO_COUNTER));
        assert!(!Sync::NO_COUNTER.has_counter());
        let e: CanFrame = Sync::NO_COUNTER.encode().unwrap();
        assert_eq!((e.raw_id(), e.data()), (0x80, &[][..]));
        let e: CanFrame = Sync { counter: 7 }.encode().unwrap();
        assert_eq!(e.data(), &[7]);
        let r = CanFrame::new_remote(embedded_can::StandardId::new(0x80).unwrap(), 0).unwrap();
        assert!(Sync::decode(&r).is_err(), "a remote frame is not a SYNC");
    }
}
