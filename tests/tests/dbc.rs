//! `can/shoulder.dbc` and the core's codec agree, signal by signal.
//!
//! The DBC is parsed with the `can-dbc` crate; frames are packed and
//! unpacked by a generic DBC signal codec (little-endian bit fields, two's
//! complement, `physical = raw * factor + offset`; `shoulder_tests::dbc`,
//! and the packer below) written from the DBC semantics, independent of the
//! core's codec.

use can_dbc::{Dbc, Message as DbcMessage, MessageId, ValueType};
use embedded_can::Frame;
use rand::Rng;
use shoulder_canopen::cob_id::{self, CobId};
use shoulder_canopen::emcy::Emcy;
use shoulder_canopen::heartbeat::Heartbeat;
use shoulder_canopen::nmt::{Nmt, NmtCommand, NmtState};
use shoulder_canopen::pdo::{self, Feedback, RawSetpoints};
use shoulder_canopen::sdo::{ObjectAddress, SdoData, SdoRequest, SdoResponse};
use shoulder_canopen::sync::Sync;
use shoulder_canopen::{CanFrame, DecodeError, Malformed, Message, NodeId, MASTER_NODE_ID};
use shoulder_tests::dbc::{unpack, unpack_raw, SignalRange};
use shoulder_tests::rng;

fn dbc_text() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../can/shoulder.dbc");
    std::fs::read_to_string(path).expect("can/shoulder.dbc")
}

fn with_dbc<R>(f: impl FnOnce(&Dbc) -> R) -> R {
    let text = dbc_text();
    let dbc = Dbc::try_from(text.as_str()).expect("DBC parses");
    f(&dbc)
}

fn node(i: u8) -> NodeId {
    NodeId::new(i).unwrap()
}

fn message(dbc: &Dbc, id: u16) -> &DbcMessage {
    dbc.messages
        .iter()
        .find(|m| m.id == MessageId::Standard(id))
        .unwrap_or_else(|| panic!("DBC has no message 0x{id:03X}"))
}

/// Packs physical values (by signal name) into a frame payload.
fn pack(m: &DbcMessage, values: &[(&str, f64)]) -> Vec<u8> {
    let mut word = 0u64;
    for (name, v) in values {
        let s = m
            .signals
            .iter()
            .find(|s| s.name == *name)
            .unwrap_or_else(|| panic!("no signal {name}"));
        let raw = ((v - s.offset) / s.factor).round() as i64;
        let mask = (1u64 << s.size) - 1;
        word |= ((raw as u64) & mask) << s.start_bit;
    }
    word.to_le_bytes()[..m.size as usize].to_vec()
}

fn signal<'a>(m: &'a DbcMessage, name: &str) -> &'a can_dbc::Signal {
    m.signals
        .iter()
        .find(|s| s.name == name)
        .unwrap_or_else(|| panic!("{} has no signal {name}", m.name))
}

/// Every identifier the codec knows for nodes 1..=4 and the master.
fn codec_ids() -> Vec<u16> {
    let mut ids = vec![cob_id::NMT, cob_id::SYNC, cob_id::RPDO_SETPOINTS];
    for i in 1..=4 {
        let n = node(i);
        for c in [
            CobId::Emcy(n),
            CobId::Feedback(n),
            CobId::SdoResponse(n),
            CobId::SdoRequest(n),
            CobId::Heartbeat(n),
        ] {
            ids.push(c.raw());
        }
    }
    ids.push(CobId::Heartbeat(MASTER_NODE_ID).raw());
    ids.sort();
    ids
}

#[test]
fn the_dbc_has_exactly_the_codecs_frames_with_its_lengths() {
    with_dbc(|dbc| {
        let mut ids: Vec<u16> = dbc
            .messages
            .iter()
            .map(|m| match m.id {
                MessageId::Standard(id) => id,
                MessageId::Extended(_) => panic!("extended id in the DBC"),
            })
            .collect();
        ids.sort();
        assert_eq!(ids, codec_ids());
        for m in &dbc.messages {
            let MessageId::Standard(id) = m.id else {
                unreachable!()
            };
            let len = match CobId::classify(id).unwrap() {
                CobId::Nmt => 2,
                CobId::Sync => 1,
                CobId::Setpoints => pdo::SETPOINTS_LEN,
                CobId::Feedback(_) => pdo::FEEDBACK_LEN,
                CobId::Emcy(_) | CobId::SdoRequest(_) | CobId::SdoResponse(_) => 8,
                CobId::Heartbeat(_) => 1,
            };
            assert_eq!(m.size, len as u64, "{}", m.name);
            // Signals lie inside the frame and do not overlap.
            let mut used = 0u64;
            for s in &m.signals {
                assert!(s.start_bit + s.size <= 8 * len as u64, "{}", s.name);
                let bits = if s.size == 64 {
                    u64::MAX
                } else {
                    ((1u64 << s.size) - 1) << s.start_bit
                };
                assert_eq!(used & bits, 0, "{} overlaps", s.name);
                used |= bits;
            }
        }
    });
}

#[test]
fn scales_and_ranges_match_the_codec_constants() {
    with_dbc(|dbc| {
        let sp = message(dbc, cob_id::RPDO_SETPOINTS);
        for i in 1..=4 {
            let s = signal(sp, &format!("Force{i}"));
            assert_eq!((s.start_bit, s.size), (16 * (i - 1), 16));
            assert_eq!(s.value_type, ValueType::Signed);
            assert_eq!((s.factor, s.offset), (pdo::FORCE_FACTOR_N, 0.0));
            assert_eq!(
                (s.min_value(), s.max_value()),
                (-pdo::FORCE_RANGE_N, pdo::FORCE_RANGE_N)
            );
            assert_eq!(s.unit, "N");
        }
        for i in 1..=4u8 {
            let m = message(dbc, CobId::Feedback(node(i)).raw());
            let p = signal(m, &format!("Position{i}"));
            assert_eq!(
                (p.factor, p.offset, p.min_value()),
                (pdo::POSITION_FACTOR_M, 0.0, 0.0)
            );
            assert!(
                (p.max_value() - pdo::POSITION_RAW_MAX as f64 * pdo::POSITION_FACTOR_M).abs()
                    < 1e-12
            );
            assert_eq!(p.size, 20);
            assert_eq!(p.unit, "m");
            let f = signal(m, &format!("LoadForce{i}"));
            assert_eq!((f.factor, f.offset), (pdo::FORCE_FACTOR_N, 0.0));
            assert_eq!(
                (f.min_value(), f.max_value()),
                (-pdo::FORCE_RANGE_N, pdo::FORCE_RANGE_N)
            );
            let c = signal(m, &format!("Counter{i}"));
            assert_eq!((c.min_value(), c.max_value()), (0.0, 240.0));
        }
        let sync = signal(message(dbc, cob_id::SYNC), "SYNC_Counter");
        assert_eq!((sync.min_value(), sync.max_value()), (1.0, 240.0));
    });
}

/// For every frame-valued signal with a range narrower than its raw type:
/// raw values at the DBC range's ends decode, one step outside is
/// malformed (out of range).
#[test]
fn the_codec_rejects_exactly_the_values_outside_the_dbc_ranges() {
    with_dbc(|dbc| {
        let checks: Vec<(u16, &str)> = vec![
            (cob_id::SYNC, "SYNC_Counter"),
            (cob_id::RPDO_SETPOINTS, "Force1"),
            (cob_id::RPDO_SETPOINTS, "Force4"),
            (0x182, "Counter2"),
            (0x183, "LoadForce3"),
        ];
        for (id, name) in checks {
            let m = message(dbc, id);
            let s = signal(m, name);
            // Fill the other signals with valid values.
            let base: Vec<(&str, f64)> = m
                .signals
                .iter()
                .filter(|o| o.name != name)
                .map(|o| (o.name.as_str(), o.min_value().max(0.0).min(o.max_value())))
                .collect();
            let raw_min = ((s.min_value() - s.offset) / s.factor).round() as i64;
            let raw_max = ((s.max_value() - s.offset) / s.factor).round() as i64;
            for (raw, ok) in [
                (raw_min, true),
                (raw_max, true),
                (raw_min - 1, false),
                (raw_max + 1, false),
            ] {
                let (lo, hi) = match s.value_type {
                    ValueType::Signed => (-(1i64 << (s.size - 1)), (1i64 << (s.size - 1)) - 1),
                    ValueType::Unsigned => (0, (1i64 << s.size) - 1),
                };
                if raw < lo || raw > hi {
                    continue;
                }
                let mut vals = base.clone();
                vals.push((name, raw as f64 * s.factor + s.offset));
                let data = pack(m, &vals);
                assert_eq!(unpack_raw(s, &data), raw);
                let f = CanFrame::standard(id, &data).unwrap();
                let r = Message::decode(&f);
                if ok {
                    assert!(r.is_ok(), "{name} raw {raw}: {r:?}");
                } else {
                    assert!(
                        matches!(r, Err(DecodeError::Malformed(Malformed::OutOfRange { .. }))),
                        "{name} raw {raw}: {r:?}"
                    );
                }
            }
        }
    });
}

#[test]
fn random_values_round_trip_codec_to_dbc_and_back() {
    let mut r = rng(0xCA4);
    with_dbc(|dbc| {
        let sp_msg = message(dbc, cob_id::RPDO_SETPOINTS);
        for _ in 0..2000 {
            // Setpoints: codec encodes, the DBC decodes.
            let forces: [f64; 4] = std::array::from_fn(|_| r.random_range(-1300.0..1300.0));
            let (sp, _) = RawSetpoints::saturating(&forces, 1200.0).unwrap();
            let f: CanFrame = sp.encode().unwrap();
            for (i, force) in forces.iter().enumerate() {
                let v = unpack(signal(sp_msg, &format!("Force{}", i + 1)), f.data());
                let want = force.clamp(-1200.0, 1200.0);
                assert!((v - want).abs() <= 0.05 + 1e-9, "{v} vs {want}");
                assert_eq!(v, sp.newtons::<f64>()[i]);
            }
            // The DBC encodes, the codec decodes.
            let vals: Vec<(String, f64)> = (1..=4)
                .map(|i| (format!("Force{i}"), forces[i - 1].clamp(-1200.0, 1200.0)))
                .collect();
            let refs: Vec<(&str, f64)> = vals.iter().map(|(n, v)| (n.as_str(), *v)).collect();
            let g = CanFrame::standard(cob_id::RPDO_SETPOINTS, &pack(sp_msg, &refs)).unwrap();
            assert_eq!(RawSetpoints::decode(&g).unwrap(), sp);

            // Feedback of a random drive.
            let i: u8 = r.random_range(1..=4);
            let m = message(dbc, CobId::Feedback(node(i)).raw());
            let counter: u8 = r.random_range(0..=240);
            let pos: f64 = r.random_range(0.0..1.0);
            let force: f64 = r.random_range(-1999.0..1999.0);
            let status: u8 = r.random_range(0..16);
            let fb = Feedback::saturating(node(i), counter, pos, force, status).unwrap();
            let f: CanFrame = fb.encode().unwrap();
            let d = f.data();
            assert_eq!(unpack(signal(m, &format!("Counter{i}")), d), counter as f64);
            assert!((unpack(signal(m, &format!("Position{i}")), d) - pos).abs() <= 0.5e-6 + 1e-12);
            assert_eq!(unpack(signal(m, &format!("Status{i}")), d), status as f64);
            assert!((unpack(signal(m, &format!("LoadForce{i}")), d) - force).abs() <= 0.05 + 1e-9);
            let names = [
                format!("Counter{i}"),
                format!("Position{i}"),
                format!("Status{i}"),
                format!("LoadForce{i}"),
            ];
            let data = pack(
                m,
                &[
                    (names[0].as_str(), counter as f64),
                    (names[1].as_str(), pos),
                    (names[2].as_str(), status as f64),
                    (names[3].as_str(), force),
                ],
            );
            let g = CanFrame::standard(CobId::Feedback(node(i)).raw(), &data).unwrap();
            assert_eq!(Feedback::decode(node(i), &g).unwrap(), fb);
        }
    });
}

#[test]
fn service_frames_decode_the_same_both_ways() {
    let mut r = rng(0x5D0);
    with_dbc(|dbc| {
        // SYNC.
        let m = message(dbc, cob_id::SYNC);
        for c in 1..=240u8 {
            let f: CanFrame = Sync { counter: c }.encode().unwrap();
            assert_eq!(unpack(signal(m, "SYNC_Counter"), f.data()), c as f64);
        }
        // NMT: every command to every node, against the DBC's value table.
        let m = message(dbc, cob_id::NMT);
        let text = dbc_text();
        for (cmd, name) in [
            (NmtCommand::Start, "Start"),
            (NmtCommand::Stop, "Stop"),
            (NmtCommand::EnterPreOperational, "EnterPreOperational"),
            (NmtCommand::ResetNode, "ResetNode"),
            (NmtCommand::ResetCommunication, "ResetCommunication"),
        ] {
            for target in [None, Some(node(1)), Some(node(4))] {
                let f: CanFrame = Nmt {
                    command: cmd,
                    target,
                }
                .encode()
                .unwrap();
                let code = unpack(signal(m, "NMT_Command"), f.data()) as u8;
                assert!(
                    text.contains(&format!("{code} \"{name}\"")),
                    "{name} = {code}"
                );
                assert_eq!(
                    unpack(signal(m, "NMT_Node"), f.data()) as u8,
                    target.map_or(0, |n| n.get())
                );
            }
        }
        // Heartbeats, drives and master.
        for (id, n) in [(1u8, "1"), (2, "2"), (3, "3"), (4, "4"), (127, "Master")] {
            let m = message(dbc, CobId::Heartbeat(node(id)).raw());
            for (st, name) in [
                (NmtState::BootUp, "BootUp"),
                (NmtState::Stopped, "Stopped"),
                (NmtState::Operational, "Operational"),
                (NmtState::PreOperational, "PreOperational"),
            ] {
                let f: CanFrame = Heartbeat {
                    node: node(id),
                    state: st,
                }
                .encode()
                .unwrap();
                let v = unpack(signal(m, &format!("Heartbeat{n}_State")), f.data()) as u8;
                assert!(text.contains(&format!("{v} \"{name}\"")));
            }
        }
        // EMCY and SDO with random content.
        for _ in 0..500 {
            let i: u8 = r.random_range(1..=4);
            let e = Emcy {
                node: node(i),
                code: r.random(),
                register: r.random(),
                detail: r.random(),
            };
            let f: CanFrame = e.encode().unwrap();
            let m = message(dbc, CobId::Emcy(node(i)).raw());
            assert_eq!(
                unpack(signal(m, &format!("EMCY{i}_ErrorCode")), f.data()) as u16,
                e.code
            );
            assert_eq!(
                unpack(signal(m, &format!("EMCY{i}_ErrorRegister")), f.data()) as u8,
                e.register
            );
            let detail = unpack(signal(m, &format!("EMCY{i}_Detail")), f.data()) as u64;
            let mut b = [0u8; 8];
            b[..5].copy_from_slice(&e.detail);
            assert_eq!(detail, u64::from_le_bytes(b));

            let a = ObjectAddress::new(r.random(), r.random());
            let v: u32 = r.random();
            let req = SdoRequest::Download(a, SdoData::u32(v));
            let f: CanFrame = req.encode(node(i)).unwrap();
            let m = message(dbc, CobId::SdoRequest(node(i)).raw());
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_RxCommand")), f.data()) as u8,
                0x23
            );
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_RxIndex")), f.data()) as u16,
                a.index
            );
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_RxSubIndex")), f.data()) as u8,
                a.sub
            );
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_RxData")), f.data()) as u32,
                v
            );
            let resp = SdoResponse::Upload(a, SdoData::u16(v as u16));
            let f: CanFrame = resp.encode(node(i)).unwrap();
            let m = message(dbc, CobId::SdoResponse(node(i)).raw());
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_TxCommand")), f.data()) as u8,
                0x4B
            );
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_TxIndex")), f.data()) as u16,
                a.index
            );
            assert_eq!(
                unpack(signal(m, &format!("SDO{i}_TxData")), f.data()) as u32,
                v & 0xFFFF
            );
        }
    });
}
