//! CAN transports: one narrow trait ([`Transport`]) with two
//! implementations, SocketCAN ([`crate::socketcan_bus::SocketCanBus`], Linux)
//! and an in-process virtual bus ([`crate::virtual_bus::VirtualBus`]) with the
//! same behaviour.

use shoulder_canopen::master::BusState;
use shoulder_canopen::CanFrame;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The interface name that selects the in-process virtual bus.
pub const VIRTUAL: &str = "virtual";

/// A frame with the time it was received (or sent), since the Unix epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TimedFrame {
    /// Receive time since 1970-01-01 UTC.
    pub time: Duration,
    /// The frame.
    pub frame: CanFrame,
}

/// A bus condition the controller reports with an error frame. The error
/// states the master acts on (warning, error passive, bus-off) are the
/// protocol's [`BusState`], carried as they are: no second list to map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BusCondition {
    /// The controller's error state: [`BusState::Warning`] (counters at the
    /// warning level, 96), [`BusState::Passive`] (error passive, a counter
    /// at 128 or more) or [`BusState::BusOff`] (the controller no longer
    /// takes part in bus traffic).
    State(BusState),
    /// The controller was restarted after bus-off.
    Restarted,
    /// Back to error active.
    Active,
    /// Another bus error (no ACK, stuff error, lost arbitration, ...).
    Other(u32),
}

// The error states by their own names, usable as values and in patterns
// (`BusCondition::BusOff`), as the transports spell them.
#[allow(non_upper_case_globals)]
impl BusCondition {
    /// [`BusCondition::State`] of [`BusState::Warning`].
    pub const Warning: BusCondition = BusCondition::State(BusState::Warning);
    /// [`BusCondition::State`] of [`BusState::Passive`].
    pub const Passive: BusCondition = BusCondition::State(BusState::Passive);
    /// [`BusCondition::State`] of [`BusState::BusOff`].
    pub const BusOff: BusCondition = BusCondition::State(BusState::BusOff);
}

impl std::fmt::Display for BusCondition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BusCondition::State(BusState::Warning) => f.write_str("error warning"),
            BusCondition::State(BusState::Passive) => f.write_str("error passive"),
            BusCondition::State(BusState::BusOff) => f.write_str("bus-off"),
            BusCondition::Restarted => f.write_str("controller restarted"),
            BusCondition::Active => f.write_str("error active"),
            BusCondition::Other(bits) => write!(f, "bus error (class 0x{bits:08X})"),
        }
    }
}

/// What a receive call returns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Received {
    /// A data or remote frame.
    Frame(TimedFrame),
    /// An error frame.
    Error(Duration, BusCondition),
}

/// An acceptance filter: a frame passes when `id & mask == self.id & mask`
/// (SocketCAN semantics, 11-bit ids).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Filter {
    /// Identifier.
    pub id: u32,
    /// Mask.
    pub mask: u32,
}

impl Filter {
    /// `true` when the identifier passes.
    pub fn accepts(&self, id: u32) -> bool {
        id & self.mask == self.id & self.mask
    }
}

/// Transport errors.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The interface could not be opened.
    #[error("cannot open CAN interface {iface}: {reason}")]
    Open {
        /// The interface.
        iface: String,
        /// Why.
        reason: String,
    },
    /// An I/O error on an open interface.
    #[error("CAN interface {iface}: {source}")]
    Io {
        /// The interface.
        iface: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The controller is bus-off: frames cannot be sent.
    #[error("CAN interface {iface} is bus-off")]
    BusOff {
        /// The interface.
        iface: String,
    },
    /// The virtual bus has no other endpoint left.
    #[error("virtual bus closed")]
    Closed,
    /// The simulation behind a lockstep bus failed (`shoulder_sim::lockstep`).
    #[error("simulation: {0}")]
    Simulation(String),
}

/// The `embedded-can` view of a transport error, for code written against
/// the `embedded_can` traits.
///
/// `embedded_can::ErrorKind` (0.4) names only what a controller reports about
/// one frame (overrun, bit, stuff, CRC, form, acknowledge) and has no bus-off
/// or I/O kind, so:
/// - [`BusError::Io`] with `ENOBUFS` or `EAGAIN` (the TX queue stayed full
///   for the whole write timeout) is [`Overrun`](embedded_can::ErrorKind::Overrun),
///   as `socketcan` reports a controller's TX or RX buffer overflow;
/// - [`BusError::BusOff`] is [`Other`](embedded_can::ErrorKind::Other): bus-off
///   is the controller's reaction to its error counter passing 255, not an
///   error of its own, and the error frames that led there (reported as
///   [`BusCondition`]s) carry the cause (`socketcan` maps its own bus-off
///   cause to `Other` too);
/// - everything else is `Other`.
impl embedded_can::Error for BusError {
    fn kind(&self) -> embedded_can::ErrorKind {
        match self {
            BusError::Io { source, .. }
                if source.raw_os_error() == Some(libc::ENOBUFS)
                    || source.kind() == std::io::ErrorKind::WouldBlock =>
            {
                embedded_can::ErrorKind::Overrun
            }
            BusError::Io { .. }
            | BusError::BusOff { .. }
            | BusError::Open { .. }
            | BusError::Closed
            | BusError::Simulation(_) => embedded_can::ErrorKind::Other,
        }
    }
}

/// A CAN interface: send, receive with a timeout, filter.
///
/// Frames sent by one endpoint are received by every other endpoint of the
/// same bus (not by the sender itself unless [`Transport::set_receive_own`]
/// asked for it), as on a real bus with SocketCAN's default loopback.
pub trait Transport: Send {
    /// Sends one frame (blocking up to the transport's write timeout).
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError>;
    /// Receives one frame or error frame; `Ok(None)` when `timeout` passed.
    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, BusError>;
    /// Replaces the acceptance filters (empty: accept everything).
    fn set_filters(&mut self, filters: &[Filter]) -> Result<(), BusError>;
    /// Also receive the frames this endpoint sends.
    fn set_receive_own(&mut self, on: bool) -> Result<(), BusError>;
    /// The interface name.
    fn name(&self) -> &str;
}

/// Now, since the Unix epoch.
pub fn now() -> Duration {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default()
}

/// Opens `iface`: [`VIRTUAL`] is refused here (an in-process bus must be
/// shared by endpoints of one process: use [`crate::virtual_bus::VirtualBus`]),
/// anything else is a SocketCAN interface.
pub fn open(iface: &str) -> Result<Box<dyn Transport>, BusError> {
    if iface == VIRTUAL {
        return Err(BusError::Open {
            iface: iface.into(),
            reason: "the virtual bus exists only inside one process; this command needs a \
                     SocketCAN interface (e.g. vcan0)"
                .into(),
        });
    }
    Ok(Box::new(crate::socketcan_bus::SocketCanBus::open(iface)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use embedded_can::{Error as _, ErrorKind};

    #[test]
    fn bus_errors_have_an_embedded_can_kind() {
        let io = |source| BusError::Io {
            iface: "can0".into(),
            source,
        };
        let os = std::io::Error::from_raw_os_error;
        // TX queue full for the whole write timeout: a buffer overrun.
        assert_eq!(io(os(libc::ENOBUFS)).kind(), ErrorKind::Overrun);
        assert_eq!(io(os(libc::EAGAIN)).kind(), ErrorKind::Overrun);
        assert_eq!(
            io(std::io::ErrorKind::WouldBlock.into()).kind(),
            ErrorKind::Overrun
        );
        // Any other I/O error, bus-off and the rest: no more specific kind.
        assert_eq!(io(os(libc::EIO)).kind(), ErrorKind::Other);
        assert_eq!(io(os(libc::ENETDOWN)).kind(), ErrorKind::Other);
        let bus_off = BusError::BusOff {
            iface: "can0".into(),
        };
        assert_eq!(bus_off.kind(), ErrorKind::Other);
        let open = BusError::Open {
            iface: "can0".into(),
            reason: "no".into(),
        };
        assert_eq!(open.kind(), ErrorKind::Other);
        assert_eq!(BusError::Closed.kind(), ErrorKind::Other);
        assert_eq!(BusError::Simulation("x".into()).kind(), ErrorKind::Other);
        // Usable where an `embedded_can::Error` is expected.
        fn kind_of(e: &impl embedded_can::Error) -> ErrorKind {
            e.kind()
        }
        assert_eq!(kind_of(&BusError::Closed), ErrorKind::Other);
    }
}
