//! `Message::decode` on arbitrary frames: standard or extended id, data or
//! remote, 0 to 8 bytes. Whatever decodes must re-encode to a frame that
//! decodes to the same message, and every error must format.
#![no_main]

use embedded_can::{ExtendedId, Frame, Id, StandardId};
use libfuzzer_sys::fuzz_target;
use shoulder_canopen::{CanFrame, Message};

fuzz_target!(|data: &[u8]| {
    // Byte 0: flags (bit 0 extended, bit 1 remote), bytes 1..5: id,
    // byte 5: length (remote frames), the rest: data (at most 8 bytes).
    if data.len() < 6 {
        return;
    }
    let flags = data[0];
    let raw = u32::from_le_bytes([data[1], data[2], data[3], data[4]]);
    let id: Id = if flags & 1 != 0 {
        match ExtendedId::new(raw & 0x1FFF_FFFF) {
            Some(id) => id.into(),
            None => return,
        }
    } else {
        match StandardId::new((raw & 0x7FF) as u16) {
            Some(id) => id.into(),
            None => return,
        }
    };
    let payload = &data[6..data.len().min(14)];
    let frame = if flags & 2 != 0 {
        CanFrame::new_remote(id, (data[5] % 9) as usize)
    } else {
        CanFrame::new(id, payload)
    };
    let Some(frame) = frame else { return };
    match Message::decode(&frame) {
        Ok(m) => {
            let again: CanFrame = m.encode().expect("a decoded message must re-encode");
            assert!(again.data().len() <= 8 && !again.is_extended() && !again.is_remote_frame());
            let back = Message::decode(&again).expect("a re-encoded message must decode");
            assert_eq!(back, m, "decode(encode(m)) != m for {frame:?}");
            if let Message::Setpoints(sp) = m {
                for f in sp.newtons::<f64>() {
                    assert!(f.is_finite() && f.abs() <= 2000.0 + 1e-9);
                }
            }
            if let Message::Feedback(fb) = m {
                let (p, f) = (fb.position::<f64>(), fb.force::<f64>());
                assert!(p.is_finite() && (0.0..=1.048_575 + 1e-9).contains(&p));
                assert!(f.is_finite() && f.abs() <= 2000.0 + 1e-9);
            }
        }
        Err(e) => {
            let _ = e.to_string();
        }
    }
});
