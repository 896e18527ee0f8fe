//! Property tests of the CAN protocol: decoding any frame never panics,
//! decodes re-encode to the same bytes, and a drive fed arbitrary traffic
//! never sends an undecodable frame nor commands a force beyond its limit.

use embedded_can::Frame;
use proptest::prelude::*;
use shoulder_canopen::drive::{DriveCommand, DriveConfig, DriveNode, DriveSample};
use shoulder_canopen::{CanFrame, Message, NodeId};

fn frame() -> impl Strategy<Value = CanFrame> {
    (0u16..0x800, proptest::collection::vec(any::<u8>(), 0..=8))
        .prop_map(|(id, d)| CanFrame::standard(id, &d).unwrap())
}

/// Frames aimed at drive 1: the ids it consumes, with any payload.
fn drive_frame() -> impl Strategy<Value = CanFrame> {
    (
        prop_oneof![
            Just(0x000u16),
            Just(0x080),
            Just(0x200),
            Just(0x601),
            Just(0x77F),
            0u16..0x800
        ],
        proptest::collection::vec(any::<u8>(), 0..=8),
    )
        .prop_map(|(id, d)| CanFrame::standard(id, &d).unwrap())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(4000))]

    #[test]
    fn decode_is_total_and_reencodes_exactly(f in frame()) {
        if let Ok(m) = Message::decode(&f) {
            match m {
                // SDO decoding drops bytes that carry nothing (unused data
                // bytes of an upload request, a short download or segment,
                // the bits CiA 301 marks unused): the message, re-encoded,
                // decodes to itself.
                Message::SdoRequest(..) | Message::SdoResponse(..) => {
                    let g: CanFrame = m.encode().unwrap();
                    prop_assert_eq!(g.raw_id(), f.raw_id());
                    prop_assert_eq!(Message::decode(&g), Ok(m));
                }
                _ => {
                    let g: CanFrame = m.encode().unwrap();
                    prop_assert_eq!(g, f);
                }
            }
        }
    }

    #[test]
    fn a_drive_survives_any_traffic(frames in proptest::collection::vec(drive_frame(), 1..200), pos in 0.0f64..1.0, force in -3000.0f64..3000.0) {
        let mut d = DriveNode::new(DriveConfig::new(NodeId::new(1).unwrap()));
        let sample = DriveSample { position_m: pos, force_n: force };
        let mut now = 0u64;
        let mut out: Vec<CanFrame> = d.poll::<CanFrame>(now).into_iter().collect();
        for f in &frames {
            now += 250;
            out.extend(d.on_frame(f, now, &sample).frames);
            out.extend(d.poll::<CanFrame>(now));
            if let DriveCommand::Force(x) = d.command::<f64>() {
                prop_assert!(x.is_finite() && x.abs() <= d.force_limit::<f64>() + 1e-9);
            }
        }
        for g in &out {
            prop_assert!(Message::decode(g).is_ok(), "undecodable {:?}", g);
            prop_assert!(g.data().len() <= 8);
        }
    }
}
