//! The drive fixture the PDO and device-profile tests share: drive 3 in a
//! known state, SDO reads and writes framed by hand (CiA 301), and a
//! bit-level PDO decoder written independently of `pdo_map`.

use super::drive::{DriveConfig, DriveNode, DriveSample, DriveState};
use super::{CanFrame, NodeId};
use embedded_can::Frame;
use std::vec::Vec;

pub(crate) const NODE: u8 = 3;

pub(crate) const SAMPLE: DriveSample<f64> = DriveSample {
    position_m: 0.287714,
    force_n: -123.4,
};

pub(crate) fn f(id: u16, data: &[u8]) -> CanFrame {
    CanFrame::standard(id, data).unwrap()
}

/// Drive `NODE`, booted, master heartbeat seen.
pub(crate) fn drive() -> DriveNode {
    let mut d = DriveNode::new(DriveConfig::new(NodeId::new(NODE).unwrap()));
    let _ = d.poll::<CanFrame>(0);
    let _ = d.on_frame(&f(0x77F, &[0x05]), 0, &SAMPLE);
    d
}

pub(crate) fn on(d: &mut DriveNode, frame: CanFrame) -> Vec<CanFrame> {
    d.on_frame(&frame, 0, &SAMPLE).frames.into_iter().collect()
}

pub(crate) fn start(d: &mut DriveNode) {
    let _ = on(d, f(0x000, &[0x01, NODE]));
    assert_eq!(d.state(), DriveState::Operational);
}

/// An SDO download of `v` (`len` bytes, expedited with size): the abort
/// code, or `None` when it was accepted.
pub(crate) fn write(d: &mut DriveNode, index: u16, sub: u8, v: u32, len: usize) -> Option<u32> {
    let cs = match len {
        1 => 0x2F,
        2 => 0x2B,
        _ => 0x23,
    };
    let i = index.to_le_bytes();
    let b = v.to_le_bytes();
    let out = on(
        d,
        f(
            0x600 + NODE as u16,
            &[cs, i[0], i[1], sub, b[0], b[1], b[2], b[3]],
        ),
    );
    assert_eq!(out.len(), 1);
    let r = out[0].data();
    assert_eq!(&r[1..4], &[i[0], i[1], sub]);
    match r[0] {
        0x60 => None,
        0x80 => Some(u32::from_le_bytes([r[4], r[5], r[6], r[7]])),
        other => panic!("answer {other:#x}"),
    }
}

pub(crate) fn read(d: &mut DriveNode, index: u16, sub: u8) -> u32 {
    let i = index.to_le_bytes();
    let out = on(
        d,
        f(0x600 + NODE as u16, &[0x40, i[0], i[1], sub, 0, 0, 0, 0]),
    );
    let r = out[0].data();
    assert_eq!(r[0] & 0xE3, 0x43, "{r:02X?}");
    u32::from_le_bytes([r[4], r[5], r[6], r[7]])
}

/// Bits `offset..offset + len` of `data`, bit 0 the least significant bit
/// of byte 0 (CiA 301), read one bit at a time.
pub(crate) fn bits(data: &[u8], offset: usize, len: usize) -> u64 {
    (0..len).fold(0u64, |acc, i| {
        let bit = offset + i;
        acc | (u64::from((data[bit / 8] >> (bit % 8)) & 1) << i)
    })
}

/// Drive `NODE`, booted, master heartbeat seen, Operational.
pub(crate) fn operational() -> DriveNode {
    let mut d = drive();
    start(&mut d);
    d
}
