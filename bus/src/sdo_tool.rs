//! The service tools over a [`Transport`]: a blocking SDO client (read and
//! write any object of any node, expedited or segmented), NMT commands and
//! the node scan. `host sdo`, `host nmt` and `host scan` are these
//! functions; the tests run them on the in-process bus exactly as the
//! binary runs them on SocketCAN.
//!
//! The transfers are [`shoulder_canopen::sdo_client::SdoClient`] (the same
//! sans-I/O client the master uses) driven by the wall clock. While a
//! transfer runs the transport's acceptance filters pass only the server's
//! responses (`0x580 + node`), so a busy bus (1 kHz process data) does not
//! fill the tool's queue; they are opened again (accept all) afterwards.
//!
//! Errors ([`ToolError`]) name the node, the object and, for an abort, the
//! code and its CiA 301 meaning
//! ([`shoulder_canopen::abort_codes::meaning`]).

use crate::transport::{BusError, Filter, Received, Transport};
use shoulder_canopen::abort_codes;
use shoulder_canopen::cob_id::{HEARTBEAT_BASE, SDO_TX_BASE};
use shoulder_canopen::heartbeat::Heartbeat;
use shoulder_canopen::nmt::{Nmt, NmtCommand, NmtState};
use shoulder_canopen::sdo::{ObjectAddress, SdoRequest, SdoResponse};
use shoulder_canopen::sdo_client::{Mode, Outcome, SdoClient, SdoError};
use shoulder_canopen::{CanFrame, Message, NodeId};
use std::collections::BTreeMap;
use std::time::{Duration, Instant};

/// The longest value the tools read or write (bytes).
pub const MAX_VALUE: usize = 4096;

/// The default SDO response timeout of the tools (ms): python-canopen's
/// default is 300 ms; the emulated VM of the test tier needs more margin.
pub const DEFAULT_TIMEOUT_MS: u64 = 500;

/// What went wrong in a tool's transfer.
#[derive(Debug, thiserror::Error)]
pub enum ToolError {
    /// The transport.
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The server aborted the transfer.
    #[error(
        "node {node}, object 0x{:04X}:{:02X}: SDO abort 0x{code:08X} ({})",
        address.index, address.sub, abort_codes::meaning_or_unknown(*code)
    )]
    Aborted {
        /// The server.
        node: u8,
        /// The object.
        address: ObjectAddress,
        /// The abort code.
        code: u32,
    },
    /// The server broke the protocol; the tool aborted with `code`.
    #[error(
        "node {node}, object 0x{:04X}:{:02X}: the server broke the SDO protocol, \
         the tool aborted with 0x{code:08X} ({})",
        address.index, address.sub, abort_codes::meaning_or_unknown(*code)
    )]
    Protocol {
        /// The server.
        node: u8,
        /// The object.
        address: ObjectAddress,
        /// The abort code sent.
        code: u32,
    },
    /// No response in time (the tool sent abort `0x05040000`).
    #[error(
        "node {node}, object 0x{:04X}:{:02X}: no SDO response within {ms} ms \
         (abort 0x05040000 sent: SDO protocol timed out)",
        address.index, address.sub
    )]
    Timeout {
        /// The server.
        node: u8,
        /// The object.
        address: ObjectAddress,
        /// The timeout.
        ms: u64,
    },
    /// A frame could not be encoded (not expected for valid node ids).
    #[error("{0}")]
    Encode(shoulder_canopen::EncodeError),
    /// The value is longer than the tool's buffer or the frame allows.
    #[error(
        "node {node}, object 0x{:04X}:{:02X}: value longer than {MAX_VALUE} bytes",
        address.index, address.sub
    )]
    TooLong {
        /// The server.
        node: u8,
        /// The object.
        address: ObjectAddress,
    },
}

impl ToolError {
    /// The abort code on the bus (the server's, or the one the tool sent),
    /// if any.
    pub fn abort_code(&self) -> Option<u32> {
        match self {
            ToolError::Aborted { code, .. } | ToolError::Protocol { code, .. } => Some(*code),
            ToolError::Timeout { .. } => Some(shoulder_canopen::sdo::abort::TIMEOUT),
            _ => None,
        }
    }
}

/// Result with [`ToolError`].
pub type Result<T> = std::result::Result<T, ToolError>;

fn sdo_filter(node: NodeId) -> [Filter; 1] {
    [Filter {
        id: (SDO_TX_BASE + node.get() as u16) as u32,
        mask: 0x7FF,
    }]
}

/// One transfer of `client`, from its first frame to its end.
fn transfer(
    bus: &mut dyn Transport,
    client: &mut SdoClient<MAX_VALUE>,
    first: CanFrame,
    start: Instant,
    timeout: Duration,
) -> Result<std::result::Result<Outcome, SdoError>> {
    let node = client.node();
    bus.set_filters(&sdo_filter(node))?;
    let us = |t: Instant| t.saturating_duration_since(start).as_micros() as u64;
    let r = (|| {
        bus.send(&first)?;
        loop {
            let mut step = client.poll::<CanFrame>(us(Instant::now()));
            if step.frame.is_none() && step.done.is_none() {
                // Wake at least every 10 ms to time the transfer out.
                let wait = timeout.min(Duration::from_millis(10));
                if let Some(Received::Frame(f)) = bus.recv(wait)? {
                    step = client.on_frame(&f.frame, us(Instant::now()));
                }
            }
            if let Some(f) = step.frame {
                bus.send(&f)?;
            }
            if let Some(done) = step.done {
                return Ok(done);
            }
        }
    })();
    bus.set_filters(&[])?;
    r
}

fn error(node: NodeId, address: ObjectAddress, timeout: Duration, e: SdoError) -> ToolError {
    let node = node.get();
    match e {
        SdoError::Aborted(code) => ToolError::Aborted {
            node,
            address,
            code,
        },
        SdoError::Protocol(code) => ToolError::Protocol {
            node,
            address,
            code,
        },
        SdoError::Timeout => ToolError::Timeout {
            node,
            address,
            ms: timeout.as_millis() as u64,
        },
        SdoError::Busy | SdoError::TooLong | SdoError::Frame(_) => {
            ToolError::TooLong { node, address }
        }
    }
}

/// Reads `address` of `node` (expedited or segmented, as the server
/// answers): the bytes.
pub fn upload(
    bus: &mut dyn Transport,
    node: NodeId,
    address: ObjectAddress,
    timeout: Duration,
) -> Result<Vec<u8>> {
    let mut client = Box::new(SdoClient::<MAX_VALUE>::new(
        node,
        timeout.as_micros() as u64,
    ));
    let start = Instant::now();
    let first = client
        .upload(address, 0)
        .map_err(|e| error(node, address, timeout, e))?;
    match transfer(bus, &mut client, first, start, timeout)? {
        Ok(Outcome::Uploaded(_)) => Ok(client.data().to_vec()),
        Ok(Outcome::Downloaded) => Err(error(
            node,
            address,
            timeout,
            SdoError::Protocol(shoulder_canopen::sdo::abort::BAD_COMMAND),
        )),
        Err(e) => Err(error(node, address, timeout, e)),
    }
}

/// Writes `data` to `address` of `node`: expedited for 1 to 4 bytes
/// (unless `segmented`), segmented otherwise.
pub fn download(
    bus: &mut dyn Transport,
    node: NodeId,
    address: ObjectAddress,
    data: &[u8],
    segmented: bool,
    timeout: Duration,
) -> Result<()> {
    let mut client = Box::new(SdoClient::<MAX_VALUE>::new(
        node,
        timeout.as_micros() as u64,
    ));
    let start = Instant::now();
    let mode = if segmented {
        Mode::Segmented
    } else {
        Mode::Auto
    };
    let first = client
        .download(address, data, mode, 0)
        .map_err(|e| error(node, address, timeout, e))?;
    transfer(bus, &mut client, first, start, timeout)?
        .map(|_| ())
        .map_err(|e| error(node, address, timeout, e))
}

/// Sends an NMT command to `node` (`None`: all nodes), then listens for
/// `listen` and returns the last heartbeat state of every node heard
/// (CiA 301 NMT is unconfirmed: the heartbeats are the confirmation).
pub fn nmt(
    bus: &mut dyn Transport,
    command: NmtCommand,
    node: Option<NodeId>,
    listen: Duration,
) -> Result<BTreeMap<NodeId, NmtState>> {
    bus.set_filters(&[Filter {
        id: HEARTBEAT_BASE as u32,
        mask: 0x780,
    }])?;
    let frame: CanFrame = Nmt {
        command,
        target: node,
    }
    .encode()
    .map_err(ToolError::Encode)?;
    let r = (|| {
        bus.send(&frame)?;
        let mut seen = BTreeMap::new();
        let end = Instant::now() + listen;
        while let Some(left) = end.checked_duration_since(Instant::now()) {
            if let Some(Received::Frame(f)) = bus.recv(left)? {
                if let Ok(Message::Heartbeat(Heartbeat { node, state })) = Message::decode(&f.frame)
                {
                    seen.insert(node, state);
                }
            }
        }
        Ok(seen)
    })();
    bus.set_filters(&[])?;
    r
}

/// What [`scan`] found of one node.
#[derive(Debug)]
pub struct ScannedNode {
    /// The node.
    pub node: NodeId,
    /// `0x1000:00` device type (`None`: aborted).
    pub device_type: Option<u32>,
    /// `0x1018:01..04` vendor, product, revision, serial.
    pub identity: [Option<u32>; 4],
    /// `0x1008`, `0x1009`, `0x100A`: device name, hardware and software
    /// version.
    pub strings: [Option<String>; 3],
    /// The last heartbeat state heard during the scan.
    pub state: Option<NmtState>,
    /// The reads that failed (an object the node lacks: its abort).
    pub errors: Vec<ToolError>,
}

/// The result of [`scan`].
#[derive(Debug, Default)]
pub struct ScanReport {
    /// The nodes that answered the SDO probe, by node id.
    pub nodes: Vec<ScannedNode>,
    /// Nodes heard only by their heartbeat (no SDO answer: Stopped, or no
    /// SDO server), with their state.
    pub heartbeat_only: Vec<(NodeId, NmtState)>,
}

/// The identity sub-indices [`scan`] reads.
pub const IDENTITY: [ObjectAddress; 4] = [
    ObjectAddress::new(0x1018, 1),
    ObjectAddress::new(0x1018, 2),
    ObjectAddress::new(0x1018, 3),
    ObjectAddress::new(0x1018, 4),
];

/// The string objects [`scan`] reads.
pub const STRINGS: [ObjectAddress; 3] = [
    ObjectAddress::new(0x1008, 0),
    ObjectAddress::new(0x1009, 0),
    ObjectAddress::new(0x100A, 0),
];

/// The device type, which [`scan`] probes every node with.
pub const DEVICE_TYPE: ObjectAddress = ObjectAddress::new(0x1000, 0);

fn u32_of(bytes: &[u8]) -> Option<u32> {
    (bytes.len() == 4).then(|| u32::from_le_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
}

/// Scans `nodes`: an upload of `0x1000` is sent to every one of them at
/// once, and a node whose answer (a value or an abort) does not come
/// within `timeout` is absent. Each node that answered is then read one
/// object at a time: `0x1018:01..04` and the strings `0x1008`, `0x1009`,
/// `0x100A`. Heartbeats heard meanwhile give the nodes' states.
pub fn scan(
    bus: &mut dyn Transport,
    nodes: std::ops::RangeInclusive<u8>,
    timeout: Duration,
) -> Result<ScanReport> {
    let probe_filters = [
        Filter {
            id: SDO_TX_BASE as u32,
            mask: 0x780,
        },
        Filter {
            id: HEARTBEAT_BASE as u32,
            mask: 0x780,
        },
    ];
    bus.set_filters(&probe_filters)?;
    let mut states: BTreeMap<NodeId, NmtState> = BTreeMap::new();
    let mut answered: BTreeMap<NodeId, std::result::Result<u32, ToolError>> = BTreeMap::new();
    let listen = |bus: &mut dyn Transport,
                  until: Instant,
                  states: &mut BTreeMap<NodeId, NmtState>,
                  answered: &mut BTreeMap<NodeId, std::result::Result<u32, ToolError>>|
     -> Result<()> {
        while let Some(left) = until.checked_duration_since(Instant::now()) {
            let Some(Received::Frame(f)) = bus.recv(left)? else {
                continue;
            };
            let id = f.frame.raw_id();
            if (HEARTBEAT_BASE as u32 + 1..=HEARTBEAT_BASE as u32 + 127).contains(&id) {
                if let Ok(Message::Heartbeat(Heartbeat { node, state })) = Message::decode(&f.frame)
                {
                    states.insert(node, state);
                }
            } else if let Some(node) = id
                .checked_sub(SDO_TX_BASE as u32)
                .and_then(|n| u8::try_from(n).ok())
                .and_then(NodeId::new)
            {
                match SdoResponse::decode(&f.frame) {
                    Ok(SdoResponse::Upload(a, d)) if a == DEVICE_TYPE => {
                        answered.insert(node, Ok(d.as_u32()));
                    }
                    Ok(SdoResponse::Abort(a, code)) if a == DEVICE_TYPE => {
                        let e = ToolError::Aborted {
                            node: node.get(),
                            address: a,
                            code,
                        };
                        answered.insert(node, Err(e));
                    }
                    Ok(SdoResponse::UploadInit(a, _)) if a == DEVICE_TYPE => {
                        // A segmented answer to a 4-byte object: present,
                        // but its value is not read here.
                        let e = ToolError::Protocol {
                            node: node.get(),
                            address: a,
                            code: shoulder_canopen::sdo::abort::BAD_COMMAND,
                        };
                        answered.insert(node, Err(e));
                        let abort: CanFrame = SdoRequest::Abort(
                            DEVICE_TYPE,
                            shoulder_canopen::sdo::abort::BAD_COMMAND,
                        )
                        .encode(node)
                        .map_err(ToolError::Encode)?;
                        bus.send(&abort)?;
                    }
                    _ => {}
                }
            }
        }
        Ok(())
    };
    let r = (|| {
        for n in nodes.clone() {
            let Some(node) = NodeId::new(n) else {
                continue;
            };
            let f: CanFrame = SdoRequest::Upload(DEVICE_TYPE)
                .encode(node)
                .map_err(ToolError::Encode)?;
            bus.send(&f)?;
        }
        listen(bus, Instant::now() + timeout, &mut states, &mut answered)
    })();
    bus.set_filters(&[])?;
    r?;
    let mut report = ScanReport::default();
    let responders: Vec<NodeId> = answered.keys().copied().collect();
    for (node, first) in answered {
        let mut errors = Vec::new();
        let device_type = match first {
            Ok(v) => Some(v),
            Err(e) => {
                errors.push(e);
                None
            }
        };
        let mut identity = [None; 4];
        for (slot, a) in identity.iter_mut().zip(IDENTITY) {
            match upload(bus, node, a, timeout) {
                Ok(b) => *slot = u32_of(&b),
                Err(ToolError::Bus(e)) => return Err(ToolError::Bus(e)),
                Err(e) => errors.push(e),
            }
        }
        let mut strings: [Option<String>; 3] = Default::default();
        for (slot, a) in strings.iter_mut().zip(STRINGS) {
            match upload(bus, node, a, timeout) {
                Ok(b) => *slot = Some(String::from_utf8_lossy(&b).into_owned()),
                Err(ToolError::Bus(e)) => return Err(ToolError::Bus(e)),
                Err(e) => errors.push(e),
            }
        }
        report.nodes.push(ScannedNode {
            node,
            device_type,
            identity,
            strings,
            state: None,
            errors,
        });
    }
    // The heartbeats of the probe's window (the reads above filter them
    // out; the window is at least one timeout long).
    for n in &mut report.nodes {
        n.state = states.get(&n.node).copied();
    }
    report.heartbeat_only = states
        .iter()
        .filter(|(n, _)| !responders.contains(n))
        .filter(|(n, _)| nodes.contains(&n.get()))
        .map(|(&n, &s)| (n, s))
        .collect();
    Ok(report)
}

/// Waits until every node of `nodes` has sent its boot-up message (or any
/// heartbeat), at most `limit`: for a tool that starts the simulated
/// drives itself and must not talk to them before they boot. `true` when
/// all were heard.
pub fn wait_for_boot(bus: &mut dyn Transport, nodes: &[NodeId], limit: Duration) -> Result<bool> {
    let mut left: Vec<NodeId> = nodes.to_vec();
    let end = Instant::now() + limit;
    while !left.is_empty() {
        let Some(wait) = end.checked_duration_since(Instant::now()) else {
            break;
        };
        if let Some(Received::Frame(f)) = bus.recv(wait)? {
            if let Ok(Message::Heartbeat(Heartbeat { node, .. })) = Message::decode(&f.frame) {
                left.retain(|&n| n != node);
            }
        }
    }
    Ok(left.is_empty())
}
