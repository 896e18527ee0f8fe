//! NMT: the node-control command (`0x000`, 2 bytes) and the NMT states.

use super::cob_id::NMT;
use super::{data_frame, exact_data, DecodeError, EncodeError, NodeId, Signal};

/// NMT command specifiers (CiA 301 §7.2.8.3.1.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtCommand {
    /// `0x01`: enter Operational.
    Start,
    /// `0x02`: enter Stopped.
    Stop,
    /// `0x80`: enter Pre-operational.
    EnterPreOperational,
    /// `0x81`: reset the application (and communication).
    ResetNode,
    /// `0x82`: reset communication.
    ResetCommunication,
}

impl NmtCommand {
    /// The command specifier byte.
    pub const fn code(self) -> u8 {
        match self {
            NmtCommand::Start => 0x01,
            NmtCommand::Stop => 0x02,
            NmtCommand::EnterPreOperational => 0x80,
            NmtCommand::ResetNode => 0x81,
            NmtCommand::ResetCommunication => 0x82,
        }
    }

    /// The command of a specifier byte.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0x01 => Some(NmtCommand::Start),
            0x02 => Some(NmtCommand::Stop),
            0x80 => Some(NmtCommand::EnterPreOperational),
            0x81 => Some(NmtCommand::ResetNode),
            0x82 => Some(NmtCommand::ResetCommunication),
            _ => None,
        }
    }
}

/// An NMT command to one node or to all (`target == None`, node id 0).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Nmt {
    /// The command.
    pub command: NmtCommand,
    /// The addressed node; `None` for all nodes.
    pub target: Option<NodeId>,
}

impl Nmt {
    /// `true` when the command addresses `node`.
    pub fn addresses(&self, node: NodeId) -> bool {
        match self.target {
            None => true,
            Some(t) => t == node,
        }
    }

    /// The frame.
    pub fn encode<F: embedded_can::Frame>(&self) -> Result<F, EncodeError> {
        let node = self.target.map_or(0, NodeId::get);
        data_frame(NMT, &[self.command.code(), node])
    }

    /// Decodes an NMT frame (the caller checked the id).
    pub fn decode<F: embedded_can::Frame>(frame: &F) -> Result<Self, DecodeError> {
        let d = exact_data(frame, 2)?;
        let command = NmtCommand::from_code(d[0])
            .ok_or(DecodeError::out_of_range(Signal::NmtCommand, d[0] as i32))?;
        let target = match d[1] {
            0 => None,
            n => Some(NodeId::new(n).ok_or(DecodeError::out_of_range(Signal::NmtNode, n as i32))?),
        };
        Ok(Nmt { command, target })
    }
}

/// The NMT state a node reports in its heartbeat (CiA 301 §7.2.8.3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NmtState {
    /// `0x00`: the boot-up message (sent once after initialisation).
    BootUp,
    /// `0x04`.
    Stopped,
    /// `0x05`.
    Operational,
    /// `0x7F`.
    PreOperational,
}

impl NmtState {
    /// The state byte.
    pub const fn code(self) -> u8 {
        match self {
            NmtState::BootUp => 0x00,
            NmtState::Stopped => 0x04,
            NmtState::Operational => 0x05,
            NmtState::PreOperational => 0x7F,
        }
    }

    /// The state of a state byte.
    pub const fn from_code(code: u8) -> Option<Self> {
        match code {
            0x00 => Some(NmtState::BootUp),
            0x04 => Some(NmtState::Stopped),
            0x05 => Some(NmtState::Operational),
            0x7F => Some(NmtState::PreOperational),
            _ => None,
        }
    }

    /// A short lower-case name.
    pub const fn name(self) -> &'static str {
        match self {
            NmtState::BootUp => "boot-up",
            NmtState::Stopped => "stopped",
            NmtState::Operational => "operational",
            NmtState::PreOperational => "pre-operational",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CanFrame, Malformed};
    use embedded_can::Frame;

    #[test]
    fn every_command_round_trips_and_bytes_match_cia301() {
        let all = [
            (NmtCommand::Start, 0x01),
            (NmtCommand::Stop, 0x02),
            (NmtCommand::EnterPreOperational, 0x80),
            (NmtCommand::ResetNode, 0x81),
            (NmtCommand::ResetCommunication, 0x82),
        ];
        for (command, byte) in all {
            for target in [None, NodeId::new(3)] {
                let nmt = Nmt { command, target };
                let f: CanFrame = nmt.encode().unwrap();
                assert_eq!(f.data(), &[byte, target.map_or(0, |n| n.get())]);
                assert_eq!(Nmt::decode(&f), Ok(nmt));
            }
        }
    }

    #[test]
    fn bad_frames_are_malformed() {
        let f = CanFrame::standard(0, &[0x03, 0]).unwrap();
        assert_eq!(
            Nmt::decode(&f),
            Err(DecodeError::out_of_range(Signal::NmtCommand, 3))
        );
        let f = CanFrame::standard(0, &[0x01, 0x80]).unwrap();
        assert!(Nmt::decode(&f).unwrap_err().is_malformed());
        let f = CanFrame::standard(0, &[0x01]).unwrap();
        assert_eq!(
            Nmt::decode(&f),
            Err(DecodeError::Malformed(Malformed::WrongLength {
                id: 0,
                expected: 2,
                got: 1
            }))
        );
    }
}
