//! Heartbeat (`0x700 + n`, 1 byte: the NMT state): the frame, the producer
//! timer and the consumer that watches another node's heartbeat.

use super::cob_id::HEARTBEAT_BASE;
use super::nmt::NmtState;
use super::{data_frame, exact_data, DecodeError, EncodeError, NodeId, Signal};

/// A heartbeat (or, with [`NmtState::BootUp`], the boot-up message).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Heartbeat {
    /// The producing node.
    pub node: NodeId,
    /// Its state.
    pub state: NmtState,
}

impl Heartbeat {
    /// The frame.
    pub fn encode<F: embedded_can::Frame>(&self) -> Result<F, EncodeError> {
        data_frame(
            HEARTBEAT_BASE + self.node.get() as u16,
            &[self.state.code()],
        )
    }

    /// Decodes a heartbeat of `node` (the caller classified the id).
    pub fn decode<F: embedded_can::Frame>(node: NodeId, frame: &F) -> Result<Self, DecodeError> {
        let d = exact_data(frame, 1)?;
        let state = NmtState::from_code(d[0]).ok_or(DecodeError::out_of_range(
            Signal::HeartbeatState,
            d[0] as i32,
        ))?;
        Ok(Heartbeat { node, state })
    }
}

/// The producer side: when the next heartbeat is due (object `0x1017`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatProducer {
    period_us: u64,
    next_us: u64,
}

impl HeartbeatProducer {
    /// A producer with period `period_ms` (0 disables it), first due at
    /// `now_us`.
    pub fn new(period_ms: u16, now_us: u64) -> Self {
        HeartbeatProducer {
            period_us: period_ms as u64 * 1000,
            next_us: now_us,
        }
    }

    /// The period in ms.
    pub fn period_ms(&self) -> u16 {
        (self.period_us / 1000) as u16
    }

    /// Changes the period; the next heartbeat is due one period from now.
    pub fn set_period(&mut self, period_ms: u16, now_us: u64) {
        self.period_us = period_ms as u64 * 1000;
        self.next_us = now_us + self.period_us;
    }

    /// When the next heartbeat is due (µs), `None` if disabled.
    pub fn next_due_us(&self) -> Option<u64> {
        (self.period_us != 0).then_some(self.next_us)
    }

    /// `true` (once per period) when a heartbeat is due at `now_us`.
    pub fn due(&mut self, now_us: u64) -> bool {
        if self.period_us == 0 || now_us < self.next_us {
            return false;
        }
        // Skip missed periods instead of bursting.
        let late = (now_us - self.next_us) / self.period_us;
        self.next_us += (late + 1) * self.period_us;
        true
    }

    /// When the next heartbeat is due (µs), `None` if disabled.
    pub fn next_due(&self) -> Option<u64> {
        (self.period_us != 0).then_some(self.next_us)
    }
}

/// What a consumer knows about the watched node.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Liveness {
    /// No heartbeat seen yet (monitoring starts with the first one).
    Unknown,
    /// Heartbeats arrive in time; the last state.
    Alive(NmtState),
    /// The consumer time passed without a heartbeat.
    Lost,
}

/// The consumer side (object `0x1016`): a node is lost when no heartbeat
/// arrived within `timeout_ms` of the previous one.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeartbeatConsumer {
    /// The watched node.
    pub node: NodeId,
    timeout_us: u64,
    last_us: Option<u64>,
    liveness: Liveness,
}

impl HeartbeatConsumer {
    /// Watches `node` with consumer time `timeout_ms` (0 disables the
    /// timeout; heartbeats are still recorded).
    pub fn new(node: NodeId, timeout_ms: u16) -> Self {
        HeartbeatConsumer {
            node,
            timeout_us: timeout_ms as u64 * 1000,
            last_us: None,
            liveness: Liveness::Unknown,
        }
    }

    /// Records a heartbeat of the watched node (others are ignored).
    pub fn on_heartbeat(&mut self, hb: &Heartbeat, now_us: u64) {
        if hb.node == self.node {
            self.last_us = Some(now_us);
            self.liveness = Liveness::Alive(hb.state);
        }
    }

    /// Checks the timeout; returns `true` exactly once, when the node
    /// becomes [`Liveness::Lost`].
    pub fn check(&mut self, now_us: u64) -> bool {
        if let (Some(last), Liveness::Alive(_)) = (self.last_us, self.liveness) {
            if self.timeout_us != 0 && now_us.saturating_sub(last) > self.timeout_us {
                self.liveness = Liveness::Lost;
                return true;
            }
        }
        false
    }

    /// The current liveness.
    pub fn liveness(&self) -> Liveness {
        self.liveness
    }

    /// Forgets the node (after a reset): back to [`Liveness::Unknown`].
    pub fn reset(&mut self) {
        self.last_us = None;
        self.liveness = Liveness::Unknown;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::CanFrame;
    use embedded_can::Frame;

    #[test]
    fn frame_bytes_and_states() {
        let node = NodeId::new(2).unwrap();
        for (state, byte) in [
            (NmtState::BootUp, 0),
            (NmtState::Stopped, 4),
            (NmtState::Operational, 5),
            (NmtState::PreOperational, 0x7F),
        ] {
            let f: CanFrame = Heartbeat { node, state }.encode().unwrap();
            assert_eq!(f.raw_id(), 0x702);
            assert_eq!(f.data(), &[byte]);
            assert_eq!(Heartbeat::decode(node, &f), Ok(Heartbeat { node, state }));
        }
        let f = CanFrame::standard(0x702, &[1]).unwrap();
        assert!(Heartbeat::decode(node, &f).unwrap_err().is_malformed());
    }

    #[test]
    fn producer_fires_once_per_period_and_skips_missed_ones() {
        let mut p = HeartbeatProducer::new(100, 0);
        assert!(p.due(0));
        assert!(!p.due(99_999));
        assert!(p.due(100_000));
        assert!(!p.due(100_001));
        // 1 s late: one heartbeat, then the schedule continues.
        assert!(p.due(1_150_000));
        assert!(!p.due(1_199_999));
        assert!(p.due(1_200_000));
        let mut off = HeartbeatProducer::new(0, 0);
        assert!(!off.due(10_000_000));
    }

    #[test]
    fn consumer_detects_loss_once() {
        let node = NodeId::new(0x7F).unwrap();
        let mut c = HeartbeatConsumer::new(node, 50);
        assert!(!c.check(1_000_000), "no loss before the first heartbeat");
        let hb = Heartbeat {
            node,
            state: NmtState::Operational,
        };
        c.on_heartbeat(&hb, 0);
        assert!(!c.check(50_000));
        assert!(c.check(50_001));
        assert_eq!(c.liveness(), Liveness::Lost);
        assert!(!c.check(60_000));
        c.on_heartbeat(&hb, 70_000);
        assert_eq!(c.liveness(), Liveness::Alive(NmtState::Operational));
    }
}
