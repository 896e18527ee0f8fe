//! One drive against the CiA 301 rules of this issue: both SYNC forms and
//! `0x1005`, the error history `0x1003`, the error behaviour `0x1029`,
//! silence but heartbeat in Stopped, every NMT frame.

use super::drive::{DriveConfig, DriveNode, DriveSample, DriveState};
use super::message::Message;
use super::nmt::NmtState;
use super::sdo::abort;
use super::{CanFrame, NodeId};
use embedded_can::{Frame, StandardId};
use std::vec::Vec;

const NODE: u8 = 3;

const SAMPLE: DriveSample<f64> = DriveSample {
    position_m: 0.3,
    force_n: 12.5,
};

fn f(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::standard(id, data).unwrap()
}

/// Drive 3 after boot-up (Pre-operational), the master's heartbeat seen at
/// time 0.
fn drive() -> DriveNode {
    let mut d = DriveNode::new(DriveConfig::new(NodeId::new(NODE).unwrap()));
    let _ = d.poll::<CanFrame>(0);
    let _ = d.on_frame(&f(0x77F, &[0x05]), 0, &SAMPLE);
    d
}

fn on(d: &mut DriveNode, frame: CanFrame, now: u64) -> Vec<CanFrame> {
    d.on_frame(&frame, now, &SAMPLE)
        .frames
        .into_iter()
        .collect()
}

fn nmt(d: &mut DriveNode, cs: u8, now: u64) -> Vec<CanFrame> {
    on(d, f(0x000, &[cs, NODE]), now)
}

/// An SDO request's 8 bytes; the answer's.
fn sdo(d: &mut DriveNode, req: [u8; 8]) -> [u8; 8] {
    let out = on(d, f(0x600 + NODE as u16, &req), 0);
    assert_eq!(out.len(), 1, "{req:02X?}");
    assert_eq!(out[0].raw_id(), 0x580 + NODE as u32);
    out[0].data().try_into().unwrap()
}

fn read_u32(d: &mut DriveNode, index: u16, sub: u8) -> u32 {
    let i = index.to_le_bytes();
    let r = sdo(d, [0x40, i[0], i[1], sub, 0, 0, 0, 0]);
    assert_eq!(r[0] & 0xE3, 0x43, "expedited with size: {r:02X?}");
    let len = 4 - ((r[0] >> 2) & 3) as usize;
    let mut b = [0u8; 4];
    b[..len].copy_from_slice(&r[4..4 + len]);
    u32::from_le_bytes(b)
}

fn write_u8(d: &mut DriveNode, index: u16, sub: u8, v: u8) -> [u8; 8] {
    let i = index.to_le_bytes();
    sdo(d, [0x2F, i[0], i[1], sub, v, 0, 0, 0])
}

fn abort_frame(index: u16, sub: u8, code: u32) -> [u8; 8] {
    let i = index.to_le_bytes();
    let c = code.to_le_bytes();
    [0x80, i[0], i[1], sub, c[0], c[1], c[2], c[3]]
}

/// The EMCYs among `frames`: (code, error register).
fn emcys(frames: &[CanFrame]) -> Vec<(u16, u8)> {
    frames
        .iter()
        .filter(|g| g.raw_id() == 0x080 + NODE as u32)
        .map(|g| (u16::from_le_bytes([g.data()[0], g.data()[1]]), g.data()[2]))
        .collect()
}

#[test]
fn sync_with_and_without_counter_answers_with_the_echo() {
    let mut d = drive();
    let _ = nmt(&mut d, 0x01, 0);
    assert_eq!(d.state(), DriveState::Operational);
    // CiA 301's default SYNC: no data. The echo is 0.
    let out = on(&mut d, f(0x080, &[]), 10);
    assert_eq!(out.len(), 1);
    assert_eq!((out[0].raw_id(), out[0].data()[0]), (0x183, 0));
    assert_eq!(d.last_sync(), Some(0));
    // With counter: echoed.
    let out = on(&mut d, f(0x080, &[7]), 20);
    assert_eq!((out[0].raw_id(), out[0].data()[0]), (0x183, 7));
    // Counter 0 or 241, 2 bytes, a remote frame: no feedback.
    for bad in [f(0x080, &[0]), f(0x080, &[241]), f(0x080, &[1, 2])] {
        let r = d.on_frame(&bad, 30, &SAMPLE);
        assert!(r.frames.is_empty() && r.error.is_some_and(|e| e.is_malformed()));
    }
    let remote = CanFrame::new_remote(StandardId::new(0x080).unwrap(), 0).unwrap();
    assert!(d.on_frame(&remote, 30, &SAMPLE).frames.is_empty());
    // 0x1005: the SYNC moves to 0x0A0; 0x080 is then no SYNC.
    let _ = nmt(&mut d, 0x80, 40);
    assert_eq!(read_u32(&mut d, 0x1005, 0), 0x80);
    assert_eq!(
        sdo(&mut d, [0x23, 0x05, 0x10, 0, 0xA0, 0, 0, 0]),
        [0x60, 0x05, 0x10, 0, 0, 0, 0, 0]
    );
    // The producer bit (30) and 29-bit ids are refused.
    for v in [0x4000_0080u32, 0x2000_0080, 0, 0x800] {
        let b = v.to_le_bytes();
        assert_eq!(
            sdo(&mut d, [0x23, 0x05, 0x10, 0, b[0], b[1], b[2], b[3]]),
            abort_frame(0x1005, 0, abort::VALUE_RANGE),
            "{v:#x}"
        );
    }
    let _ = nmt(&mut d, 0x01, 50);
    assert!(on(&mut d, f(0x080, &[]), 60).is_empty());
    let out = on(&mut d, f(0x0A0, &[]), 70);
    assert_eq!((out[0].raw_id(), out[0].data()[0]), (0x183, 0));
    // Reset communication: back to 0x080.
    let _ = nmt(&mut d, 0x82, 80);
    assert_eq!(read_u32(&mut d, 0x1005, 0), 0x80);
}

/// The error history after a sequence of EMCYs is the sent EMCYs' codes
/// (error resets left out), newest first, eight kept, each with the error
/// register of its frame in bits 16..23.
#[test]
fn error_history_follows_the_emcys_sent() {
    let mut d = drive();
    let mut sent: Vec<CanFrame> = Vec::new();
    let _ = nmt(&mut d, 0x01, 0);
    // A malformed setpoint frame: 0x8210 at the next poll.
    sent.extend(on(&mut d, f(0x200, &[1, 2, 3]), 1_000));
    sent.extend(d.poll::<CanFrame>(1_000));
    // A NaN sensor on a SYNC: 0x5000.
    let nan = DriveSample {
        position_m: f64::NAN,
        force_n: 0.0,
    };
    sent.extend(d.on_frame(&f(0x080, &[1]), 2_000, &nan).frames);
    // The master's heartbeat lost (150 ms): 0x8130, then back: 0x0000.
    sent.extend(d.poll::<CanFrame>(160_000));
    sent.extend(on(&mut d, f(0x77F, &[0x05]), 170_000));
    // Bus-off recoveries: 0x8140 each.
    for i in 0..6 {
        sent.extend(d.on_bus_off_recovered::<CanFrame>(200_000 + i));
    }
    let e = emcys(&sent);
    let codes: Vec<u16> = e.iter().map(|x| x.0).collect();
    assert_eq!(
        codes,
        [0x8210, 0x5000, 0x8130, 0x0000, 0x8140, 0x8140, 0x8140, 0x8140, 0x8140, 0x8140]
    );
    let want: Vec<u32> = e
        .iter()
        .rev()
        .filter(|x| x.0 != 0)
        .take(8)
        .map(|&(c, reg)| c as u32 | (reg as u32) << 16)
        .collect();
    assert_eq!(want.len(), 8, "9 errors, 8 kept");
    assert_eq!(d.error_history(), &want[..]);
    assert_eq!(read_u32(&mut d, 0x1003, 0), 8);
    for (i, w) in want.iter().enumerate() {
        assert_eq!(read_u32(&mut d, 0x1003, i as u8 + 1), *w, "sub {}", i + 1);
    }
    assert_eq!(
        sdo(&mut d, [0x40, 0x03, 0x10, 9, 0, 0, 0, 0]),
        abort_frame(0x1003, 9, abort::NO_SUBINDEX)
    );
    // Sub 0: only 0 may be written, and clears; the fields are ro.
    assert_eq!(
        write_u8(&mut d, 0x1003, 0, 1),
        abort_frame(0x1003, 0, abort::VALUE_RANGE)
    );
    assert_eq!(
        sdo(&mut d, [0x23, 0x03, 0x10, 1, 0, 0, 0, 0]),
        abort_frame(0x1003, 1, abort::READ_ONLY)
    );
    assert_eq!(read_u32(&mut d, 0x1003, 0), 8);
    assert_eq!(
        write_u8(&mut d, 0x1003, 0, 0),
        [0x60, 0x03, 0x10, 0, 0, 0, 0, 0]
    );
    assert_eq!(read_u32(&mut d, 0x1003, 0), 0);
    assert_eq!(read_u32(&mut d, 0x1003, 1), 0);
    assert!(d.error_history().is_empty());
}

/// `0x1029:01` on a communication error, for each value and each state:
/// the master's heartbeat lost, and a bus-off recovery.
#[test]
fn error_behaviour_each_value_in_each_state() {
    use DriveState::*;
    // CiA 301 §7.4.8.29: 0 Pre-operational (only from Operational),
    // 1 no change, 2 Stopped.
    let table = [
        (0, Operational, PreOperational),
        (0, PreOperational, PreOperational),
        (0, Stopped, Stopped),
        (1, Operational, Operational),
        (1, PreOperational, PreOperational),
        (1, Stopped, Stopped),
        (2, Operational, Stopped),
        (2, PreOperational, Stopped),
        (2, Stopped, Stopped),
    ];
    for (value, from, to) in table {
        for bus_off in [false, true] {
            let mut d = drive();
            if value != 0 {
                assert_eq!(
                    write_u8(&mut d, 0x1029, 1, value),
                    [0x60, 0x29, 0x10, 1, 0, 0, 0, 0]
                );
            }
            assert_eq!(read_u32(&mut d, 0x1029, 1), value as u32);
            let cs = match from {
                Operational => 0x01,
                Stopped => 0x02,
                _ => 0x80,
            };
            let _ = nmt(&mut d, cs, 0);
            assert_eq!(d.state(), from);
            let out: Vec<CanFrame> = if bus_off {
                d.on_bus_off_recovered(1_000).into_iter().collect()
            } else {
                let _ = d.poll::<CanFrame>(150_000);
                assert_eq!(d.state(), from, "not lost yet at 150 ms");
                d.poll(150_001).into_iter().collect()
            };
            let what = if bus_off { "bus-off" } else { "heartbeat lost" };
            assert_eq!(d.state(), to, "0x1029 = {value}, {from:?}, {what}");
            let code = if bus_off { 0x8140 } else { 0x8130 };
            // The EMCY goes out before the state changes, except in
            // Stopped; a state change is reported by a heartbeat at once.
            let e = emcys(&out);
            if from == Stopped {
                assert!(e.is_empty(), "no EMCY in Stopped");
            } else {
                assert_eq!(e.len(), 1);
                assert_eq!(e[0].0, code);
            }
            let hb: Vec<u8> = out
                .iter()
                .filter(|g| g.raw_id() == 0x700 + NODE as u32)
                .map(|g| g.data()[0])
                .collect();
            if from != to {
                assert_eq!(hb, [state_byte(to)]);
            } else {
                assert!(hb.is_empty());
            }
            assert_eq!(d.error_history()[0] & 0xFFFF, code as u32, "recorded");
        }
    }
    let mut d = drive();
    assert_eq!(
        write_u8(&mut d, 0x1029, 1, 3),
        abort_frame(0x1029, 1, abort::VALUE_RANGE)
    );
    assert_eq!(
        write_u8(&mut d, 0x1029, 0, 1),
        abort_frame(0x1029, 0, abort::READ_ONLY)
    );
}

fn state_byte(s: DriveState) -> u8 {
    match s {
        DriveState::Stopped => 0x04,
        DriveState::Operational => 0x05,
        DriveState::PreOperational => 0x7F,
        DriveState::Initialising => 0x00,
    }
}

/// In Stopped the drive sends its heartbeat and nothing else, whatever
/// reaches it (CiA 301 §7.3.2.2.3): no EMCY (the master's heartbeat lost
/// and back, a bus-off recovery), no SDO answer (any of the 256 command
/// bytes), no PDO (SYNC either form, setpoints good or bad). The dropped
/// EMCY is not sent when the drive leaves Stopped; the history has it.
#[test]
fn no_frame_but_heartbeat_in_stopped() {
    let mut d = drive();
    let _ = nmt(&mut d, 0x01, 0);
    let _ = on(&mut d, f(0x080, &[1]), 0);
    let _ = nmt(&mut d, 0x02, 0);
    assert_eq!(d.state(), DriveState::Stopped);
    let mut out: Vec<CanFrame> = Vec::new();
    let mut cs = 0u8;
    for ms in 1..=1000u64 {
        let now = ms * 1000;
        out.extend(d.poll::<CanFrame>(now));
        out.extend(on(&mut d, f(0x080, &[]), now));
        out.extend(on(&mut d, f(0x080, &[(ms % 240) as u8 + 1]), now));
        out.extend(on(
            &mut d,
            f(0x200, &[0x10, 0, 0x10, 0, 0x10, 0, 0x10, 0]),
            now,
        ));
        out.extend(on(&mut d, f(0x200, &[1]), now));
        let req = [cs, 0x08, 0x10, 0, 0, 0, 0, 0];
        out.extend(on(&mut d, f(0x600 + NODE as u16, &req), now));
        cs = cs.wrapping_add(1);
        // The master falls silent at 100 ms and comes back at 600 ms.
        if !(100..600).contains(&ms) {
            out.extend(on(&mut d, f(0x77F, &[0x05]), now));
        }
        if ms == 700 {
            out.extend(d.on_bus_off_recovered::<CanFrame>(now));
        }
    }
    assert!(!out.is_empty());
    for g in &out {
        assert_eq!(
            (g.raw_id(), g.data()),
            (0x700 + NODE as u32, &[0x04u8][..]),
            "only the Stopped heartbeat"
        );
    }
    assert_eq!(out.len(), 10, "one heartbeat per 100 ms");
    let codes: Vec<u32> = d.error_history().iter().map(|v| v & 0xFFFF).collect();
    assert_eq!(codes, [0x8140, 0x8130], "recorded, not sent");
    // Leaving Stopped: the heartbeat, no late EMCY.
    let back = nmt(&mut d, 0x80, 1_000_001);
    let later = d.poll::<CanFrame>(1_000_002);
    assert!(emcys(&back).is_empty() && emcys(&later).is_empty());
    assert!(matches!(
        Message::decode(&back[0]),
        Ok(Message::Heartbeat(h)) if h.state == NmtState::PreOperational
    ));
}

#[test]
fn a_transfer_is_dropped_by_stop_and_times_out_by_itself() {
    let mut d = drive();
    // 0x1008 segmented: initiate answered, then NMT stop and pre-op.
    assert_eq!(sdo(&mut d, [0x40, 0x08, 0x10, 0, 0, 0, 0, 0])[0], 0x41);
    let _ = nmt(&mut d, 0x02, 0);
    let _ = nmt(&mut d, 0x80, 0);
    assert_eq!(
        sdo(&mut d, [0x60, 0, 0, 0, 0, 0, 0, 0]),
        abort_frame(0, 0, abort::BAD_COMMAND)
    );
    // Opened at 5 ms, nothing for 1 s: the drive's poll aborts it.
    let _ = on(&mut d, f(0x77F, &[0x05]), 5_000);
    let out = on(&mut d, f(0x603, &[0x40, 0x08, 0x10, 0, 0, 0, 0, 0]), 5_000);
    assert_eq!(out[0].data()[0], 0x41);
    let _ = on(&mut d, f(0x77F, &[0x05]), 1_000_000);
    let early = d.poll::<CanFrame>(1_005_000);
    assert!(early.iter().all(|g| g.raw_id() != 0x583), "not before 1 s");
    let out = d.poll::<CanFrame>(1_005_001);
    let sdo_out: Vec<&CanFrame> = out.iter().filter(|g| g.raw_id() == 0x583).collect();
    assert_eq!(sdo_out.len(), 1);
    assert_eq!(sdo_out[0].data(), &abort_frame(0x1008, 0, abort::TIMEOUT));
}

/// Every NMT frame (each length, each command byte, each node byte for the
/// 2-byte form) against a booted drive: the CiA 301 command or nothing, and
/// never a panic.
#[test]
fn every_nmt_frame_gets_the_cia301_reaction() {
    let base = drive();
    for len in 0..=8usize {
        for cs in 0..=255u8 {
            let nodes: Vec<u8> = if len == 2 {
                (0..=255).collect()
            } else {
                std::vec![NODE]
            };
            for node in nodes {
                let mut data = [0u8; 8];
                data[0] = cs;
                data[1] = node;
                let mut d = base.clone();
                let r = d.on_frame(&f(0, &data[..len]), 10, &SAMPLE);
                let me = node == 0 || node == NODE;
                let want = match cs {
                    _ if len != 2 || !me => DriveState::PreOperational,
                    0x01 => DriveState::Operational,
                    0x02 => DriveState::Stopped,
                    // Enter pre-operational, reset node, reset communication.
                    0x80..=0x82 => DriveState::PreOperational,
                    _ => DriveState::PreOperational,
                };
                assert_eq!(d.state(), want, "{:02X?}", &data[..len]);
                let valid = len == 2 && matches!(cs, 0x01 | 0x02 | 0x80..=0x82) && node < 128;
                assert_eq!(r.error.is_none(), valid, "{:02X?}", &data[..len]);
                // A reset sends the boot-up; a change its heartbeat.
                let first = r.frames.first().map(|g| g.data()[0]);
                match (valid && me, cs) {
                    (true, 0x81 | 0x82) => assert_eq!(first, Some(0x00)),
                    (true, 0x01) => assert_eq!(first, Some(0x05)),
                    (true, 0x02) => assert_eq!(first, Some(0x04)),
                    _ => assert!(r.frames.is_empty(), "{:02X?}", &data[..len]),
                }
            }
        }
    }
}
