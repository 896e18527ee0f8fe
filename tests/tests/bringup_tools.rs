//! The bring-up tools `host sdo read|write`, `host nmt`, `host scan`
//! against the in-process simulated shoulder (`--iface virtual`, the same
//! code the binary runs over SocketCAN): what they read is compared with
//! the object dictionary's defaults (`canopen/src/od.rs`) and the identity
//! constants, the abort codes with the CiA 301 values (v4.2.0 table 22)
//! written out here, the bad arguments with one-line errors.

use clap::Parser;
use serde_json::Value;
use shoulder_bus::sdo_tool::{self, ToolError};
use shoulder_bus::virtual_bus::VirtualBus;
use shoulder_bus::Transport;
use shoulder_canopen::nmt::{NmtCommand, NmtState};
use shoulder_canopen::od::{self, Access, DataType, OdDefault};
use shoulder_canopen::sdo::ObjectAddress;
use shoulder_canopen::NodeId;
use shoulder_host::cli::{run, Cli};
use shoulder_host::HostError;
use shoulder_params::Params;
use shoulder_sim::virtual_sim::VirtualSim;
use std::time::Duration;

/// `host ARGS` in-process: its stdout, or its error.
fn host(args: &[&str]) -> (String, Result<(), HostError>) {
    let cli = Cli::try_parse_from(std::iter::once("host").chain(args.iter().copied()))
        .unwrap_or_else(|e| panic!("{args:?}: {e}"));
    let mut out = Vec::new();
    let r = run(&cli, &mut out);
    (String::from_utf8(out).expect("UTF-8 output"), r)
}

fn host_json(args: &[&str]) -> Value {
    let mut a = vec!["--iface", "virtual", "--json"];
    a.extend_from_slice(args);
    let (out, r) = host(&a);
    r.unwrap_or_else(|e| panic!("{args:?}: {e}"));
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{out}: {e}"))
}

fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap()
}

const T: Duration = Duration::from_millis(500);

/// The simulated shoulder on a virtual bus and a tool's endpoint on it,
/// after the drives booted.
fn shoulder() -> (VirtualBus, VirtualSim, impl Transport) {
    let bus = VirtualBus::new();
    let mut ep = bus.endpoint();
    let sim = VirtualSim::start(&bus, &Params::default(), None).unwrap();
    let drives: Vec<NodeId> = (1..=4).map(node).collect();
    assert!(sdo_tool::wait_for_boot(&mut ep, &drives, Duration::from_secs(2)).unwrap());
    (bus, sim, ep)
}

fn string_default(e: &od::OdEntry) -> &'static str {
    match e.default {
        OdDefault::Str(s) => s,
        _ => panic!("{:04X} is no string", e.index),
    }
}

#[test]
fn scan_reports_the_four_drives_with_the_dictionary_identity_and_strings() {
    let v = host_json(&["scan"]);
    assert_eq!(v["first"], 1);
    assert_eq!(v["last"], 127);
    let nodes = v["nodes"].as_array().unwrap();
    // Nodes 5..=127 did not answer the probe: absent.
    assert_eq!(
        nodes
            .iter()
            .map(|n| n["node"].as_u64().unwrap())
            .collect::<Vec<_>>(),
        [1, 2, 3, 4]
    );
    for n in nodes {
        let id = node(n["node"].as_u64().unwrap() as u8);
        assert_eq!(n["state"], "pre-operational");
        assert_eq!(n["device_type"], od::DEVICE_TYPE.default_for(id).unwrap());
        // The profile number in the low 16 bits: CiA 408 (fluid power).
        assert_eq!(n["device_type"].as_u64().unwrap() & 0xFFFF, 408);
        assert_eq!(n["vendor"], shoulder_canopen::drive::SIM_VENDOR_ID as u64);
        assert_eq!(n["vendor"], od::VENDOR_ID.default_for(id).unwrap());
        assert_eq!(n["product"], od::PRODUCT_CODE.default_for(id).unwrap());
        assert_eq!(n["revision"], od::REVISION.default_for(id).unwrap());
        // Serial numbers: 1000 + node id (od.rs, `$NODEID+1000`).
        assert_eq!(n["serial"], 1000 + id.get() as u64);
        assert_eq!(n["device_name"], string_default(&od::DEVICE_NAME));
        assert_eq!(n["hardware_version"], string_default(&od::HARDWARE_VERSION));
        assert_eq!(n["software_version"], string_default(&od::SOFTWARE_VERSION));
        assert_eq!(n["errors"].as_array().unwrap().len(), 0);
    }
    assert_eq!(v["heartbeat_only"].as_array().unwrap().len(), 0);

    // A range: only those nodes are probed.
    let v = host_json(&["scan", "--nodes", "3-9", "--timeout-ms", "200"]);
    let ids: Vec<u64> = v["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n["node"].as_u64().unwrap())
        .collect();
    assert_eq!(ids, [3, 4]);
    // The text form names every value.
    let (text, r) = host(&["--iface", "virtual", "scan", "--nodes", "2"]);
    r.unwrap();
    assert!(text.starts_with("1 node(s) answered (nodes 2-2"), "{text}");
    assert!(text.contains("serial 1002"), "{text}");
    assert!(text.contains("\"Hydraulic Shoulder drive\""), "{text}");
}

#[test]
fn every_readable_entry_reads_its_default_and_writes_read_back() {
    let (_bus, sim, mut ep) = shoulder();
    let mut checked = 0;
    for o in od::OBJECTS {
        for e in o.subs {
            let n = node(2);
            let r = sdo_tool::upload(&mut ep, n, e.address(), T);
            if !e.access.readable() {
                assert!(r.is_err(), "{:04X}:{:02X}", e.index, e.sub);
                continue;
            }
            let bytes = r.unwrap_or_else(|err| panic!("{err}"));
            if e.access == Access::Ro && e.pdo_mappable {
                // A process input (the feedback TPDO's values): the drive's
                // measured state, not a default. The leg length must be a
                // leg length (docs/design.md: legs of 0.1-0.45 m).
                if e.index == 0x2004 {
                    let mut w = [0u8; 4];
                    w.copy_from_slice(&bytes);
                    let um = u32::from_le_bytes(w);
                    assert!((100_000..450_000).contains(&um), "leg length {um} um");
                }
                continue;
            }
            match e.data_type {
                DataType::VisibleString => {
                    assert_eq!(bytes, string_default(e).as_bytes());
                }
                t => {
                    let size = t.size().unwrap();
                    assert_eq!(bytes.len(), size, "{:04X}:{:02X}", e.index, e.sub);
                    let mut w = [0u8; 8];
                    w[..size].copy_from_slice(&bytes);
                    let mut v = i64::from_le_bytes(w);
                    if t.is_signed() {
                        let shift = 64 - 8 * size as u32;
                        v = (v << shift) >> shift;
                    }
                    assert_eq!(Some(v), e.default_for(n), "{:04X}:{:02X}", e.index, e.sub);
                }
            }
            checked += 1;
        }
    }
    assert!(checked >= 20, "{checked} entries");

    // Writes, expedited and segmented, read back (the force limit 0x2000,
    // u16, 0.1 N per bit; the heartbeat period 0x1017, u16, ms).
    let fl = od::FORCE_LIMIT.address();
    sdo_tool::download(&mut ep, node(1), fl, &9000u16.to_le_bytes(), false, T).unwrap();
    assert_eq!(
        sdo_tool::upload(&mut ep, node(1), fl, T).unwrap(),
        9000u16.to_le_bytes()
    );
    sdo_tool::download(&mut ep, node(1), fl, &8000u16.to_le_bytes(), true, T).unwrap();
    assert_eq!(
        sdo_tool::upload(&mut ep, node(1), fl, T).unwrap(),
        8000u16.to_le_bytes()
    );
    // The other drives kept theirs.
    assert_eq!(
        sdo_tool::upload(&mut ep, node(4), fl, T).unwrap(),
        (od::FORCE_LIMIT.default_for(node(4)).unwrap() as u16).to_le_bytes()
    );
    sim.stop().unwrap();
}

#[test]
fn cli_reads_and_writes_typed_values() {
    let v = host_json(&["sdo", "read", "3", "1018:04"]);
    assert_eq!(v["node"], 3);
    assert_eq!(v["index"], "0x1018");
    assert_eq!(v["sub"], 4);
    assert_eq!(v["type"], "u32");
    assert_eq!(v["value"], 1003);
    assert_eq!(v["bytes"], "EB030000");
    // The type given overrides the dictionary's; segmented strings.
    let v = host_json(&["sdo", "read", "1", "0x1008", "string"]);
    assert_eq!(v["value"], string_default(&od::DEVICE_NAME));
    let v = host_json(&["sdo", "read", "1", "100A:00"]);
    assert_eq!(v["value"], string_default(&od::SOFTWARE_VERSION));
    // A signed view of an unsigned object: 0x1017 = 100 ms as i16.
    let v = host_json(&["sdo", "read", "4", "1017", "i16"]);
    assert_eq!(v["value"], 100);
    let v = host_json(&["sdo", "write", "2", "2000", "u16", "0x2328"]);
    assert_eq!(v["bytes"], "2823");
    let v = host_json(&["sdo", "write", "2", "1029:01", "u8", "2", "--segmented"]);
    assert_eq!(v["bytes"], "02");
    // A type whose size differs from the object's: an error naming both.
    let (_, r) = host(&["--iface", "virtual", "sdo", "read", "1", "1018:01", "u16"]);
    let e = r.unwrap_err().to_string();
    assert!(
        e.contains("node 1") && e.contains("0x1018:01") && e.contains("4 bytes"),
        "{e}"
    );
    // Repeated reads report their round trips.
    let v = host_json(&["sdo", "read", "1", "1008", "--repeat", "5"]);
    assert_eq!(v["round_trips_ms"]["n"], 5);
    assert!(v["round_trips_ms"]["min"].as_f64().unwrap() > 0.0);
}

/// An SDO failure through the CLI: the JSON object, the error line and the
/// exit code.
fn failure(args: &[&str]) -> (Value, String, u8) {
    let mut a = vec!["--iface", "virtual", "--json"];
    a.extend_from_slice(args);
    let (out, r) = host(&a);
    let e = r.expect_err("the transfer must fail");
    let v: Value = serde_json::from_str(out.trim()).unwrap_or_else(|x| panic!("{out}: {x}"));
    (v, e.to_string(), e.exit_code())
}

#[test]
fn aborts_name_node_object_code_and_cia301_meaning() {
    // (arguments, CiA 301 table 22 code, its meaning as the table has it)
    let cases: [(&[&str], &str, &str); 6] = [
        (
            &["sdo", "read", "3", "1234"],
            "0x06020000",
            "object does not exist in the object dictionary",
        ),
        (
            &["sdo", "read", "3", "1018:07"],
            "0x06090011",
            "sub-index does not exist",
        ),
        (
            &["sdo", "write", "1", "1000", "u32", "5"],
            "0x06010002",
            "attempt to write a read only object",
        ),
        (
            &["sdo", "write", "1", "2000", "u32", "5"],
            "0x06070010",
            "data type does not match, length of service parameter does not match",
        ),
        (
            &["sdo", "write", "1", "1029:01", "u8", "3"],
            "0x06090030",
            "invalid value for parameter (download only)",
        ),
        (
            &["sdo", "write", "1", "1008", "string", "another name"],
            "0x06010002",
            "attempt to write a read only object",
        ),
    ];
    for (args, code, meaning) in cases {
        let (v, line, exit) = failure(args);
        assert_eq!(v["abort_code"], code, "{args:?}");
        assert_eq!(v["meaning"], meaning, "{args:?}");
        assert_eq!(v["node"].as_u64().unwrap().to_string(), args[2]);
        assert_eq!(exit, 1);
        assert!(line.contains(&format!("node {}", args[2])), "{line}");
        assert!(line.contains(&format!("abort {code}")), "{line}");
        assert!(line.contains(meaning), "{line}");
        assert!(!line.contains('\n'), "{line}");
    }
    // An absent node: the timeout, and the abort the tool sent.
    let (v, line, exit) = failure(&["sdo", "read", "9", "1000", "--timeout-ms", "50"]);
    assert_eq!(v["abort_code"], "0x05040000");
    assert_eq!(v["meaning"], "SDO protocol timed out");
    assert_eq!(exit, 1);
    assert!(
        line.contains("node 9, object 0x1000:00: no SDO response within 50 ms"),
        "{line}"
    );
}

#[test]
fn bad_arguments_get_one_line_errors() {
    let cases: [(&[&str], &str); 14] = [
        (&["sdo", "read", "0", "1000"], "NODE"),
        (&["sdo", "read", "128", "1000"], "NODE"),
        (&["sdo", "read", "x1", "1000"], "NODE"),
        (&["sdo", "read", "1", "zz"], "INDEX"),
        (&["sdo", "read", "1", "10000"], "INDEX"),
        (&["sdo", "read", "1", "1018:100"], "SUB"),
        (&["sdo", "read", "1", "1018:"], "SUB"),
        (&["sdo", "write", "1", "2000", "u16", "65536"], "VALUE"),
        (&["sdo", "write", "1", "2000", "u8", "-1"], "VALUE"),
        (&["sdo", "write", "1", "2000", "i8", "128"], "VALUE"),
        (&["sdo", "write", "1", "2000", "i32", "2147483648"], "VALUE"),
        (&["sdo", "write", "1", "2000", "u32", "twelve"], "VALUE"),
        (&["nmt", "start", "200"], "NODE"),
        (&["scan", "--nodes", "9-3"], "--nodes"),
    ];
    for (args, arg) in cases {
        // The arguments are checked before any bus is opened: an interface
        // that does not exist is never reached.
        let mut a = vec!["--iface", "shoulder-none0"];
        a.extend_from_slice(args);
        let (out, r) = host(&a);
        let e = r.expect_err("must be refused");
        assert!(matches!(e, HostError::Argument { .. }), "{args:?}: {e}");
        let line = e.to_string();
        assert!(
            line.starts_with(&format!("invalid argument {arg}")),
            "{line}"
        );
        assert!(!line.contains('\n'));
        assert_eq!(e.exit_code(), 1);
        assert!(out.is_empty());
    }
    // The extremes that are fine.
    for v in ["-128", "127", "0x7F", "-0x80"] {
        let mut a = vec!["--iface", "virtual", "sdo", "write", "1", "2000", "i8"];
        a.push(v);
        let (_, r) = host(&a);
        // The server refuses an i8 for a u16 object (length), not the tool.
        let e = r.unwrap_err().to_string();
        assert!(e.contains("abort 0x06070010"), "{v}: {e}");
    }
}

#[test]
fn nmt_commands_change_the_states_the_heartbeats_show() {
    let v = host_json(&["nmt", "start"]);
    assert_eq!(v["node"], Value::Null);
    for n in 1..=4 {
        assert_eq!(v["states"][n.to_string()], "operational");
    }
    let v = host_json(&["nmt", "stop", "3"]);
    assert_eq!(v["states"]["3"], "stopped");
    assert_eq!(v["states"]["2"], "pre-operational");

    // In one session: stop node 3, then it is heard but does not answer.
    let (_bus, sim, mut ep) = shoulder();
    let s = sdo_tool::nmt(&mut ep, NmtCommand::Start, None, T).unwrap();
    assert!(
        (1..=4).all(|n| s[&node(n)] == NmtState::Operational),
        "{s:?}"
    );
    sdo_tool::nmt(&mut ep, NmtCommand::Stop, Some(node(3)), T).unwrap();
    let r = sdo_tool::scan(&mut ep, 1..=127, Duration::from_millis(300)).unwrap();
    let ids: Vec<u8> = r.nodes.iter().map(|n| n.node.get()).collect();
    assert_eq!(ids, [1, 2, 4]);
    assert!(r
        .nodes
        .iter()
        .all(|n| n.state == Some(NmtState::Operational)));
    assert_eq!(r.heartbeat_only, [(node(3), NmtState::Stopped)]);
    let e = sdo_tool::upload(&mut ep, node(3), ObjectAddress::new(0x1000, 0), T).unwrap_err();
    assert!(matches!(e, ToolError::Timeout { node: 3, .. }), "{e}");
    // Reset node: boot-up, then Pre-operational, and the force limit back
    // to its default.
    let fl = od::FORCE_LIMIT.address();
    sdo_tool::nmt(&mut ep, NmtCommand::EnterPreOperational, None, T).unwrap();
    sdo_tool::download(&mut ep, node(2), fl, &5000u16.to_le_bytes(), false, T).unwrap();
    let s = sdo_tool::nmt(&mut ep, NmtCommand::ResetNode, Some(node(2)), T).unwrap();
    assert_eq!(s[&node(2)], NmtState::PreOperational);
    assert_eq!(
        sdo_tool::upload(&mut ep, node(2), fl, T).unwrap(),
        (od::FORCE_LIMIT.default_for(node(2)).unwrap() as u16).to_le_bytes()
    );
    sim.stop().unwrap();
}
