//! The bring-up tools: `host sdo read|write`, `host nmt`, `host scan`
//! (the work is [`shoulder_bus::sdo_tool`]).
//!
//! With `--iface virtual` each command starts the simulated shoulder on the
//! in-process bus (as `host --iface virtual run` does), waits for the four
//! drives' boot-up messages and then talks to them.
//!
//! JSON (`--json`):
//! - `sdo read`: `{"node", "index", "sub", "type", "value", "bytes",
//!   "round_trip_ms"}` (`value` a number or a string; `type` null and
//!   `value` the unsigned value of up to 4 bytes, else null, for an object
//!   whose type is neither given nor in the drive's dictionary;
//!   `round_trip_ms` of the last read; with `--repeat N` also
//!   `"round_trips_ms": {"min", "p50", "max", "n"}`);
//! - `sdo write`: `{"node", "index", "sub", "type", "bytes", "round_trip_ms"}`;
//! - a failed transfer: `{"node", "index", "sub", "error", "abort_code",
//!   "meaning"}` on stdout, the error line on stderr, exit code 1;
//! - `nmt`: `{"command", "node", "states": {"1": "operational", ...}}`;
//! - `scan`: `{"first", "last", "timeout_ms", "nodes": [{"node", "state",
//!   "device_type", "vendor", "product", "revision", "serial",
//!   "device_name", "hardware_version", "software_version", "errors":
//!   [{"index", "sub", "abort_code", "meaning", "error"}]}],
//!   "heartbeat_only": [{"node", "state"}]}` (a missing value is null).

use super::args::{parse_address, parse_node, parse_node_range, parse_value};
use super::write_out;
use crate::error::{HostError, Result};
use clap::{Args, Subcommand, ValueEnum};
use serde_json::{json, Value};
use shoulder_bus::sdo_tool::{self, ToolError, DEFAULT_TIMEOUT_MS};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::{Transport, VIRTUAL};
use shoulder_canopen::abort_codes;
use shoulder_canopen::nmt::NmtCommand;
use shoulder_canopen::od::{self, DataType};
use shoulder_canopen::sdo::ObjectAddress;
use shoulder_canopen::NodeId;
use shoulder_params::Params;
use shoulder_sim::virtual_sim::VirtualSim;
use std::io::Write;
use std::time::{Duration, Instant};

/// The value types of `sdo read` / `sdo write`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ValueType {
    /// UNSIGNED8.
    U8,
    /// UNSIGNED16.
    U16,
    /// UNSIGNED32.
    U32,
    /// INTEGER8.
    I8,
    /// INTEGER16.
    I16,
    /// INTEGER32.
    I32,
    /// VISIBLE_STRING.
    String,
}

impl ValueType {
    /// The dictionary's data type.
    pub fn data_type(self) -> DataType {
        match self {
            ValueType::U8 => DataType::U8,
            ValueType::U16 => DataType::U16,
            ValueType::U32 => DataType::U32,
            ValueType::I8 => DataType::I8,
            ValueType::I16 => DataType::I16,
            ValueType::I32 => DataType::I32,
            ValueType::String => DataType::VisibleString,
        }
    }
}

/// `sdo` subcommands.
#[derive(Debug, Clone, Subcommand)]
pub enum SdoCommand {
    /// Read an object: NODE, INDEX or INDEX:SUB, optionally TYPE.
    Read(SdoReadArgs),
    /// Write an object: NODE, INDEX or INDEX:SUB, TYPE, VALUE.
    Write(SdoWriteArgs),
}

/// `sdo read` options.
#[derive(Debug, Clone, Args)]
pub struct SdoReadArgs {
    /// Node id, 1..=127.
    pub node: String,
    /// Object: INDEX or INDEX:SUB, both hexadecimal (0x optional): 1018:04, 0x1008.
    pub object: String,
    /// Value type (default: the drive dictionary's type of the object, else raw bytes).
    #[arg(value_enum)]
    pub r#type: Option<ValueType>,
    /// SDO response timeout (ms).
    #[arg(long, default_value_t = DEFAULT_TIMEOUT_MS)]
    pub timeout_ms: u64,
    /// Read it this many times and report the round-trip times.
    #[arg(long, default_value_t = 1)]
    pub repeat: u32,
}

/// `sdo write` options.
#[derive(Debug, Clone, Args)]
pub struct SdoWriteArgs {
    /// Node id, 1..=127.
    pub node: String,
    /// Object: INDEX or INDEX:SUB, both hexadecimal (0x optional).
    pub object: String,
    /// Value type.
    #[arg(value_enum)]
    pub r#type: ValueType,
    /// The value: an integer (decimal, or hexadecimal with 0x; negative for
    /// i8/i16/i32) or, for `string`, the text.
    #[arg(allow_hyphen_values = true)]
    pub value: String,
    /// Segmented transfer even for 1 to 4 bytes.
    #[arg(long)]
    pub segmented: bool,
    /// SDO response timeout (ms).
    #[arg(long, default_value_t = DEFAULT_TIMEOUT_MS)]
    pub timeout_ms: u64,
}

/// `nmt` commands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum NmtArg {
    /// Start remote node (enter Operational).
    Start,
    /// Stop remote node (enter Stopped).
    Stop,
    /// Enter Pre-operational.
    Preop,
    /// Reset node.
    Reset,
    /// Reset communication.
    ResetComm,
}

impl NmtArg {
    fn command(self) -> NmtCommand {
        match self {
            NmtArg::Start => NmtCommand::Start,
            NmtArg::Stop => NmtCommand::Stop,
            NmtArg::Preop => NmtCommand::EnterPreOperational,
            NmtArg::Reset => NmtCommand::ResetNode,
            NmtArg::ResetComm => NmtCommand::ResetCommunication,
        }
    }

    fn name(self) -> &'static str {
        match self {
            NmtArg::Start => "start",
            NmtArg::Stop => "stop",
            NmtArg::Preop => "preop",
            NmtArg::Reset => "reset",
            NmtArg::ResetComm => "reset-comm",
        }
    }
}

/// `nmt` options.
#[derive(Debug, Clone, Args)]
pub struct NmtArgs {
    /// The command.
    #[arg(value_enum)]
    pub command: NmtArg,
    /// Node id, 1..=127 (default: all nodes).
    pub node: Option<String>,
    /// Listen this long for the heartbeats that show the new states (ms).
    #[arg(long, default_value_t = 300)]
    pub listen_ms: u64,
}

/// `scan` options.
#[derive(Debug, Clone, Args)]
pub struct ScanArgs {
    /// The nodes to probe: N, FIRST-LAST or FIRST..=LAST (default 1-127).
    #[arg(long, default_value = "1-127")]
    pub nodes: String,
    /// SDO response timeout (ms): a node that has not answered the probe
    /// by then is absent.
    #[arg(long, default_value_t = DEFAULT_TIMEOUT_MS)]
    pub timeout_ms: u64,
}

fn timeout(ms: u64) -> Result<Duration> {
    if !(1..=60_000).contains(&ms) {
        return Err(HostError::arg("--timeout-ms", "must be 1..=60000 ms"));
    }
    Ok(Duration::from_millis(ms))
}

/// Runs `f` on the bus of `iface`: for `virtual`, on an endpoint of a new
/// in-process bus with the simulated shoulder on it, once its four drives
/// have booted (the shoulder is stopped afterwards).
pub fn with_bus<T>(
    iface: &str,
    params: &Params,
    f: impl FnOnce(&mut dyn Transport) -> Result<T>,
) -> Result<T> {
    if iface != VIRTUAL {
        return f(shoulder_bus::open(iface)?.as_mut());
    }
    let bus = VirtualBus::new();
    // The endpoint exists before the drives boot: it sees their boot-ups.
    let mut ep = bus.endpoint();
    let sim = VirtualSim::start(&bus, params, None)?;
    let drives: Vec<NodeId> = (1..=4).filter_map(NodeId::new).collect();
    let booted = sdo_tool::wait_for_boot(&mut ep, &drives, Duration::from_secs(2));
    let r = match booted {
        Ok(true) => f(&mut ep),
        Ok(false) => Err(HostError::Check(
            "the simulated drives did not boot within 2 s".into(),
        )),
        Err(e) => Err(e.into()),
    };
    let stopped = sim.stop();
    let v = r?;
    stopped?;
    Ok(v)
}

/// The type of a read: the one given, else the drive dictionary's.
fn read_type(given: Option<ValueType>, a: ObjectAddress) -> Option<DataType> {
    given.map(ValueType::data_type).or_else(|| {
        od::OBJECTS
            .iter()
            .filter(|o| o.index == a.index)
            .flat_map(|o| o.subs.iter())
            .find(|e| e.sub == a.sub)
            .map(|e| e.data_type)
    })
}

/// A value read, as JSON and as text.
fn decode(
    node: NodeId,
    a: ObjectAddress,
    t: Option<DataType>,
    b: &[u8],
) -> Result<(Value, String)> {
    let Some(t) = t else {
        let v = (1..=4).contains(&b.len()).then(|| {
            let mut w = [0u8; 4];
            w[..b.len()].copy_from_slice(b);
            u32::from_le_bytes(w)
        });
        let text = match v {
            Some(v) => format!("{v} (0x{v:0w$X}, {} bytes)", b.len(), w = 2 * b.len()),
            None => format!("{} bytes: {}", b.len(), hex(b)),
        };
        return Ok((json!(v), text));
    };
    if t == DataType::VisibleString {
        let s = String::from_utf8_lossy(b).into_owned();
        return Ok((json!(s), format!("{s:?}")));
    }
    let size = t.size().unwrap_or(0);
    if b.len() != size {
        return Err(HostError::Check(format!(
            "node {}, object {}: {} bytes read, a {} has {size}",
            node.get(),
            addr(a),
            b.len(),
            t.name()
        )));
    }
    let mut w = [0u8; 4];
    w[..size].copy_from_slice(b);
    let u = u32::from_le_bytes(w);
    let v: i64 = match t {
        DataType::I8 => b[0] as i8 as i64,
        DataType::I16 => i16::from_le_bytes([b[0], b[1]]) as i64,
        DataType::I32 => u as i32 as i64,
        _ => u as i64,
    };
    Ok((json!(v), format!("{v} (0x{u:0w$X})", w = 2 * size)))
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02X}")).collect()
}

fn addr(a: ObjectAddress) -> String {
    format!("0x{:04X}:{:02X}", a.index, a.sub)
}

/// A failed transfer: the JSON object (with `--json`) and the error.
fn failed(
    e: ToolError,
    node: NodeId,
    a: ObjectAddress,
    json: bool,
    out: &mut dyn Write,
) -> HostError {
    if json && !matches!(e, ToolError::Bus(_)) {
        let code = e.abort_code();
        let v = json!({"node": node.get(), "index": format!("0x{:04X}", a.index), "sub": a.sub,
            "error": e.to_string(), "abort_code": code.map(|c| format!("0x{c:08X}")),
            "meaning": code.and_then(abort_codes::meaning)});
        if let Err(w) = write_out(out, &(v.to_string() + "\n")) {
            return w;
        }
    }
    e.into()
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// `sdo read|write`.
pub fn sdo(
    iface: &str,
    params: &Params,
    cmd: &SdoCommand,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    match cmd {
        SdoCommand::Read(a) => {
            let node = parse_node(&a.node)?;
            let address = parse_address(&a.object)?;
            let timeout = timeout(a.timeout_ms)?;
            if !(1..=100_000).contains(&a.repeat) {
                return Err(HostError::arg("--repeat", "must be 1..=100000"));
            }
            let t = read_type(a.r#type, address);
            with_bus(iface, params, |bus| {
                let mut times = Vec::new();
                let mut bytes = Vec::new();
                for _ in 0..a.repeat {
                    let t0 = Instant::now();
                    bytes = sdo_tool::upload(bus, node, address, timeout)
                        .map_err(|e| failed(e, node, address, json, out))?;
                    times.push(ms(t0.elapsed()));
                }
                let (v, text) = decode(node, address, t, &bytes)?;
                let last = times.last().copied();
                times.sort_by(f64::total_cmp);
                let stats = (times.len() > 1).then(|| {
                    (
                        times[0],
                        times[times.len() / 2],
                        times[times.len() - 1],
                        times.len(),
                    )
                });
                if json {
                    let mut j = json!({"node": node.get(), "index": format!("0x{:04X}", address.index),
                        "sub": address.sub, "type": t.map(DataType::name), "value": v,
                        "bytes": hex(&bytes), "round_trip_ms": last});
                    if let Some((lo, mid, hi, n)) = stats {
                        j["round_trips_ms"] = json!({"min": lo, "p50": mid, "max": hi, "n": n});
                    }
                    return write_out(out, &(j.to_string() + "\n"));
                }
                let mut s = format!(
                    "node {}, {} ({}): {text}\n",
                    node.get(),
                    addr(address),
                    t.map_or("raw", DataType::name)
                );
                if let Some((lo, mid, hi, n)) = stats {
                    s += &format!(
                        "{n} reads, round trip min {lo:.3} ms, p50 {mid:.3} ms, max {hi:.3} ms\n"
                    );
                }
                write_out(out, &s)
            })
        }
        SdoCommand::Write(a) => {
            let node = parse_node(&a.node)?;
            let address = parse_address(&a.object)?;
            let timeout = timeout(a.timeout_ms)?;
            let t = a.r#type.data_type();
            let data = parse_value(t, &a.value)?;
            with_bus(iface, params, |bus| {
                let t0 = Instant::now();
                sdo_tool::download(bus, node, address, &data, a.segmented, timeout)
                    .map_err(|e| failed(e, node, address, json, out))?;
                let rt = ms(t0.elapsed());
                if json {
                    let j = json!({"node": node.get(), "index": format!("0x{:04X}", address.index),
                        "sub": address.sub, "type": t.name(), "bytes": hex(&data),
                        "round_trip_ms": rt});
                    return write_out(out, &(j.to_string() + "\n"));
                }
                write_out(
                    out,
                    &format!(
                        "node {}, {} ({}): written {} bytes ({})\n",
                        node.get(),
                        addr(address),
                        t.name(),
                        data.len(),
                        if a.segmented || data.len() > 4 || data.is_empty() {
                            "segmented"
                        } else {
                            "expedited"
                        }
                    ),
                )
            })
        }
    }
}

/// `nmt`.
pub fn nmt(
    iface: &str,
    params: &Params,
    a: &NmtArgs,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    let node = a.node.as_deref().map(parse_node).transpose()?;
    if a.listen_ms > 60_000 {
        return Err(HostError::arg("--listen-ms", "must be 0..=60000 ms"));
    }
    with_bus(iface, params, |bus| {
        let states = sdo_tool::nmt(
            bus,
            a.command.command(),
            node,
            Duration::from_millis(a.listen_ms),
        )?;
        if json {
            let s: serde_json::Map<String, Value> = states
                .iter()
                .map(|(n, s)| (n.get().to_string(), json!(s.name())))
                .collect();
            let j =
                json!({"command": a.command.name(), "node": node.map(NodeId::get), "states": s});
            return write_out(out, &(j.to_string() + "\n"));
        }
        let target = node.map_or("all nodes".to_string(), |n| format!("node {}", n.get()));
        let mut s = format!("NMT {} sent to {target}\n", a.command.name());
        if states.is_empty() {
            s += &format!("no heartbeat heard within {} ms\n", a.listen_ms);
        }
        for (n, st) in &states {
            s += &format!("node {}: {}\n", n.get(), st.name());
        }
        write_out(out, &s)
    })
}

fn opt_hex(v: Option<u32>) -> String {
    v.map_or("-".into(), |v| format!("0x{v:08X}"))
}

/// `scan`.
pub fn scan(
    iface: &str,
    params: &Params,
    a: &ScanArgs,
    json: bool,
    out: &mut dyn Write,
) -> Result<()> {
    let range = parse_node_range(&a.nodes)?;
    let timeout = timeout(a.timeout_ms)?;
    with_bus(iface, params, |bus| {
        let r = sdo_tool::scan(bus, range.clone(), timeout)?;
        if json {
            let nodes: Vec<Value> = r
                .nodes
                .iter()
                .map(|n| {
                    let errors: Vec<Value> = n
                        .errors
                        .iter()
                        .map(|e| {
                            let (index, sub) = match e {
                                ToolError::Aborted { address, .. }
                                | ToolError::Protocol { address, .. }
                                | ToolError::Timeout { address, .. }
                                | ToolError::TooLong { address, .. } => {
                                    (Some(address.index), Some(address.sub))
                                }
                                ToolError::Bus(_) | ToolError::Encode(_) => (None, None),
                            };
                            let code = e.abort_code();
                            json!({"index": index.map(|i| format!("0x{i:04X}")), "sub": sub,
                                "abort_code": code.map(|c| format!("0x{c:08X}")),
                                "meaning": code.and_then(abort_codes::meaning),
                                "error": e.to_string()})
                        })
                        .collect();
                    json!({"node": n.node.get(), "state": n.state.map(|s| s.name()),
                        "device_type": n.device_type, "vendor": n.identity[0],
                        "product": n.identity[1], "revision": n.identity[2], "serial": n.identity[3],
                        "device_name": n.strings[0], "hardware_version": n.strings[1],
                        "software_version": n.strings[2], "errors": errors})
                })
                .collect();
            let hb: Vec<Value> = r
                .heartbeat_only
                .iter()
                .map(|(n, s)| json!({"node": n.get(), "state": s.name()}))
                .collect();
            let j = json!({"first": range.start(), "last": range.end(),
                "timeout_ms": a.timeout_ms, "nodes": nodes, "heartbeat_only": hb});
            return write_out(out, &(j.to_string() + "\n"));
        }
        let mut s = format!(
            "{} node(s) answered (nodes {}-{}, SDO timeout {} ms)\n",
            r.nodes.len(),
            range.start(),
            range.end(),
            a.timeout_ms
        );
        let text = |v: &Option<String>| v.as_ref().map_or("-".into(), |s| format!("{s:?}"));
        for n in &r.nodes {
            s += &format!(
                "node {}: {}, device type {}, vendor {}, product {}, revision {}, serial {}\n  \
                 name {}, hardware {}, software {}\n",
                n.node.get(),
                n.state.map_or("no heartbeat heard", |s| s.name()),
                opt_hex(n.device_type),
                opt_hex(n.identity[0]),
                opt_hex(n.identity[1]),
                opt_hex(n.identity[2]),
                n.identity[3].map_or("-".into(), |v| v.to_string()),
                text(&n.strings[0]),
                text(&n.strings[1]),
                text(&n.strings[2]),
            );
            for e in &n.errors {
                s += &format!("  {e}\n");
            }
        }
        for (n, st) in &r.heartbeat_only {
            s += &format!(
                "node {}: heartbeat only ({}), no SDO answer\n",
                n.get(),
                st.name()
            );
        }
        write_out(out, &s)
    })
}
