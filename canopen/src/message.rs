//! [`Message`]: any frame of the layout, decoded by its COB-ID.

use super::cob_id::CobId;
use super::emcy::Emcy;
use super::heartbeat::Heartbeat;
use super::nmt::Nmt;
use super::pdo::{Feedback, RawSetpoints};
use super::sdo::{SdoRequest, SdoResponse};
use super::sync::Sync;
use super::{standard_id, DecodeError, EncodeError, NodeId};

/// One decoded frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Message {
    /// NMT command.
    Nmt(Nmt),
    /// SYNC.
    Sync(Sync),
    /// Emergency.
    Emcy(Emcy),
    /// Drive feedback TPDO.
    Feedback(Feedback),
    /// Broadcast setpoint RPDO.
    Setpoints(RawSetpoints),
    /// SDO request to a node.
    SdoRequest(NodeId, SdoRequest),
    /// SDO response from a node.
    SdoResponse(NodeId, SdoResponse),
    /// Heartbeat or boot-up.
    Heartbeat(Heartbeat),
}

impl Message {
    /// Decodes any frame of the layout.
    pub fn decode<F: embedded_can::Frame>(frame: &F) -> Result<Self, DecodeError> {
        let id = standard_id(frame)?;
        Ok(match CobId::classify(id)? {
            CobId::Nmt => Message::Nmt(Nmt::decode(frame)?),
            CobId::Sync => Message::Sync(Sync::decode(frame)?),
            CobId::Emcy(n) => Message::Emcy(Emcy::decode(n, frame)?),
            CobId::Feedback(n) => Message::Feedback(Feedback::decode(n, frame)?),
            CobId::Setpoints => Message::Setpoints(RawSetpoints::decode(frame)?),
            CobId::SdoRequest(n) => Message::SdoRequest(n, SdoRequest::decode(frame)?),
            CobId::SdoResponse(n) => Message::SdoResponse(n, SdoResponse::decode(frame)?),
            CobId::Heartbeat(n) => Message::Heartbeat(Heartbeat::decode(n, frame)?),
        })
    }

    /// Encodes the message.
    pub fn encode<F: embedded_can::Frame>(&self) -> Result<F, EncodeError> {
        match self {
            Message::Nmt(m) => m.encode(),
            Message::Sync(m) => m.encode(),
            Message::Emcy(m) => m.encode(),
            Message::Feedback(m) => m.encode(),
            Message::Setpoints(m) => m.encode(),
            Message::SdoRequest(n, m) => m.encode(*n),
            Message::SdoResponse(n, m) => m.encode(*n),
            Message::Heartbeat(m) => m.encode(),
        }
    }

    /// The node a message comes from (`None` for the master's frames).
    pub fn source(&self) -> Option<NodeId> {
        match self {
            Message::Emcy(m) => Some(m.node),
            Message::Feedback(m) => Some(m.node),
            Message::SdoResponse(n, _) => Some(*n),
            Message::Heartbeat(m) => Some(m.node),
            _ => None,
        }
    }
}
