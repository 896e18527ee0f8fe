//! The SDO server and client (CiA 301 §7.2.4.3) against each other, against
//! frames written out from the standard's command specifiers, and against
//! every command byte.
//!
//! Random payloads come from a fixed-seed SplitMix64 generator (seed
//! [`SEED`]), so a failure repeats.

use super::drive::{DriveConfig, DriveNode, DriveSample};
use super::od::{self, object};
use super::sdo::{abort, ObjectAddress, SdoData, SdoRequest, SdoResponse, SdoSegment};
use super::sdo_client::{Mode, Outcome, SdoClient, SdoError, Step};
use super::sdo_server::{ObjectStore, SdoServer, DEFAULT_TIMEOUT_US};
use super::{CanFrame, NodeId};
use embedded_can::Frame;
use std::vec::Vec;

/// The seed of every random payload here.
const SEED: u64 = 0x0C1A_0301_2026_1217;

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

fn n(i: u8) -> NodeId {
    NodeId::new(i).unwrap()
}

/// The test's object store: `0x2100:00` a read-write domain of up to 512
/// bytes, `0x2101:00` a read-write `u16`, `0x2102:00` a read-only 600-byte
/// value (longer than the server's buffer).
#[derive(Default)]
struct Store {
    domain: Vec<u8>,
    word: u16,
    writes: usize,
}

const DOMAIN: ObjectAddress = ObjectAddress::new(0x2100, 0);
const WORD: ObjectAddress = ObjectAddress::new(0x2101, 0);
const HUGE: ObjectAddress = ObjectAddress::new(0x2102, 0);

impl ObjectStore for Store {
    fn read(&self, a: ObjectAddress, buf: &mut [u8]) -> Result<usize, u32> {
        let v: Vec<u8> = match a {
            DOMAIN => self.domain.clone(),
            WORD => self.word.to_le_bytes().to_vec(),
            HUGE => std::vec![7; 600],
            _ => return Err(abort::NO_OBJECT),
        };
        let dst = buf.get_mut(..v.len()).ok_or(abort::GENERAL)?;
        dst.copy_from_slice(&v);
        Ok(v.len())
    }
    fn check_write(&self, a: ObjectAddress, size: Option<u32>) -> Result<(), u32> {
        match (a, size) {
            (DOMAIN, _) | (WORD, None | Some(2)) => Ok(()),
            (WORD, _) => Err(abort::LENGTH_MISMATCH),
            (HUGE, _) => Err(abort::READ_ONLY),
            _ => Err(abort::NO_OBJECT),
        }
    }
    fn write(&mut self, a: ObjectAddress, data: &[u8], sized: bool, _: u64) -> Result<(), u32> {
        self.check_write(a, None)?;
        match a {
            DOMAIN => self.domain = data.to_vec(),
            _ if !sized => self.word = u16::from_le_bytes([data[0], data[1]]),
            _ if data.len() != 2 => return Err(abort::LENGTH_MISMATCH),
            _ => self.word = u16::from_le_bytes([data[0], data[1]]),
        }
        self.writes += 1;
        Ok(())
    }
}

type Server = SdoServer<512>;

/// One request frame's 8 bytes through the server, as the drive does it:
/// the answer's 8 bytes, or none.
fn serve(s: &mut Server, store: &mut Store, bytes: [u8; 8], now: u64) -> Option<[u8; 8]> {
    let f = CanFrame::standard(0x605, &bytes).unwrap();
    let resp = match SdoRequest::decode(&f) {
        Ok(req) => s.on_request(req, store, now),
        Err(_) => Some(s.on_malformed(f.data())),
    };
    resp.map(|r| r.bytes())
}

/// A whole transfer client <-> server; the frames exchanged (both ways).
fn exchange(
    c: &mut SdoClient<512>,
    s: &mut Server,
    store: &mut Store,
    first: CanFrame,
) -> (Result<Outcome, SdoError>, usize) {
    let mut f = first;
    let mut frames = 0;
    loop {
        frames += 1;
        let req: [u8; 8] = f.data().try_into().expect("8 bytes");
        let answer = serve(s, store, req, 0).expect("an answer");
        frames += 1;
        let g = CanFrame::standard(0x585, &answer).unwrap();
        let Step { frame, done } = c.on_frame(&g, 0);
        match (frame, done) {
            (None, Some(r)) => return (r, frames),
            (Some(next), None) => f = next,
            other => panic!("{other:?}"),
        }
        assert!(frames < 200, "no end");
    }
}

/// Frames of a segmented transfer of `len` bytes: initiate and its answer,
/// then one request and one answer per 7 bytes (at least one segment).
fn segmented_frames(len: usize) -> usize {
    2 + 2 * len.div_ceil(7).max(1)
}

#[test]
fn round_trips_of_0_to_300_bytes_client_server() {
    let mut rng = SplitMix(SEED);
    let mut lens: Vec<usize> = (0..=300).collect();
    lens.extend((0..200).map(|_| (rng.next() % 301) as usize));
    for len in lens {
        let data = rng.bytes(len);
        for mode in [Mode::Auto, Mode::Segmented] {
            let mut store = Store::default();
            let mut s = Server::default();
            let mut c = SdoClient::<512>::new(n(5), 100_000);
            let f: CanFrame = c.download(DOMAIN, &data, mode, 0).unwrap();
            let (r, frames) = exchange(&mut c, &mut s, &mut store, f);
            assert_eq!(r, Ok(Outcome::Downloaded), "{len} bytes {mode:?}");
            assert_eq!(store.domain, data, "{len} bytes written");
            let expedited = mode == Mode::Auto && (1..=4).contains(&len);
            let want = if expedited { 2 } else { segmented_frames(len) };
            assert_eq!(frames, want, "download of {len} bytes {mode:?}");
            // Read it back: expedited up to 4 bytes, segmented beyond.
            let f: CanFrame = c.upload(DOMAIN, 0).unwrap();
            let (r, frames) = exchange(&mut c, &mut s, &mut store, f);
            assert_eq!(r, Ok(Outcome::Uploaded(len)), "{len} bytes");
            assert_eq!(c.data(), &data[..]);
            let want = if (1..=4).contains(&len) {
                2
            } else {
                segmented_frames(len)
            };
            assert_eq!(frames, want, "upload of {len} bytes");
            assert!(s.transfer().is_none() && !c.is_busy());
        }
    }
    // The figures of docs/can.md: 300 bytes take 43 segments, 88 frames.
    assert_eq!(segmented_frames(300), 88);
    assert_eq!(segmented_frames(24), 10);
}

#[test]
fn the_drive_strings_read_with_the_client_and_integers_write_segmented() {
    let sample = DriveSample {
        position_m: 0.3,
        force_n: 0.0,
    };
    let mut d = DriveNode::new(DriveConfig::new(n(2)));
    let _ = d.poll::<CanFrame>(0);
    let run = |d: &mut DriveNode, c: &mut SdoClient<64>, first: CanFrame| {
        let mut f = first;
        let mut frames = 0;
        loop {
            let r = d.on_frame(&f, 0, &sample);
            assert_eq!(r.frames.len(), 1);
            frames += 2;
            let step = c.on_frame(&r.frames[0], 0);
            match (step.frame, step.done) {
                (None, Some(r)) => return (r, frames),
                (Some(g), None) => f = g,
                other => panic!("{other:?}"),
            }
        }
    };
    let mut c = SdoClient::<64>::new(n(2), 100_000);
    for (e, text) in [
        (od::DEVICE_NAME, "Hydraulic Shoulder drive"),
        (od::HARDWARE_VERSION, "simulated 1.0"),
        (
            od::SOFTWARE_VERSION,
            concat!("shoulder-canopen ", env!("CARGO_PKG_VERSION")),
        ),
    ] {
        let f = c.upload(e.address(), 0).unwrap();
        let (r, frames) = run(&mut d, &mut c, f);
        assert_eq!(r, Ok(Outcome::Uploaded(text.len())));
        assert_eq!(c.data(), text.as_bytes());
        assert_eq!(frames, segmented_frames(text.len()), "{}", e.name);
    }
    // A string is const: a segmented write is refused at the initiate.
    let f = c
        .download(object::DEVICE_NAME, b"x", Mode::Segmented, 0)
        .unwrap();
    assert_eq!(
        run(&mut d, &mut c, f).0,
        Err(SdoError::Aborted(abort::READ_ONLY))
    );
    // The force limit (u16) written segmented, then with a wrong size.
    let f = c
        .download(
            object::FORCE_LIMIT,
            &9000u16.to_le_bytes(),
            Mode::Segmented,
            0,
        )
        .unwrap();
    assert_eq!(run(&mut d, &mut c, f), (Ok(Outcome::Downloaded), 4));
    assert_eq!(d.force_limit::<f64>(), 900.0);
    let f = c
        .download(object::FORCE_LIMIT, &[1, 2, 3], Mode::Segmented, 0)
        .unwrap();
    assert_eq!(
        run(&mut d, &mut c, f).0,
        Err(SdoError::Aborted(abort::LENGTH_MISMATCH))
    );
    // Segmented without a size: the length is checked at the end.
    let seg = SdoSegment::new(&[1, 2, 3]).unwrap();
    for (req, want) in [
        (
            SdoRequest::DownloadInit(object::FORCE_LIMIT, None),
            SdoResponse::Download(object::FORCE_LIMIT),
        ),
        (
            SdoRequest::DownloadSegment {
                toggle: false,
                last: true,
                data: seg,
            },
            SdoResponse::Abort(object::FORCE_LIMIT, abort::LENGTH_MISMATCH),
        ),
    ] {
        let f: CanFrame = req.encode(n(2)).unwrap();
        let r = d.on_frame(&f, 0, &sample);
        assert_eq!(SdoResponse::decode(&r.frames[0]), Ok(want));
    }
    assert_eq!(d.force_limit::<f64>(), 900.0, "nothing changed");
}

/// Expedited download with and without size indication, written out from
/// the command specifiers: `0x22` (e = 1, s = 0), `0x23`/`0x27`/`0x2B`/`0x2F`
/// (e = 1, s = 1, n = 0..3).
#[test]
fn expedited_downloads_with_and_without_size() {
    let sample = DriveSample {
        position_m: 0.3,
        force_n: 0.0,
    };
    let mut d = DriveNode::new(DriveConfig::new(n(1)));
    let _ = d.poll::<CanFrame>(0);
    let req = |d: &mut DriveNode, bytes: [u8; 8]| -> [u8; 8] {
        let f = CanFrame::standard(0x601, &bytes).unwrap();
        let r = d.on_frame(&f, 0, &sample);
        assert_eq!(r.frames.len(), 1);
        r.frames[0].data().try_into().unwrap()
    };
    // 0x2000 force limit, u16: 0x22 takes the type's 2 bytes of 4.
    assert_eq!(
        req(&mut d, [0x22, 0x00, 0x20, 0, 0x10, 0x27, 0xAA, 0xBB]),
        [0x60, 0x00, 0x20, 0, 0, 0, 0, 0]
    );
    assert_eq!(d.force_limit::<f64>(), 1000.0);
    // 0x2B: 2 bytes.
    assert_eq!(
        req(&mut d, [0x2B, 0x00, 0x20, 0, 0xE0, 0x2E, 0, 0]),
        [0x60, 0x00, 0x20, 0, 0, 0, 0, 0]
    );
    assert_eq!(d.force_limit::<f64>(), 1200.0);
    // 0x23 (4 bytes), 0x27 (3), 0x2F (1) to the u16: length mismatch.
    for cs in [0x23, 0x27, 0x2F] {
        assert_eq!(
            req(&mut d, [cs, 0x00, 0x20, 0, 1, 0, 0, 0]),
            [0x80, 0x00, 0x20, 0, 0x10, 0x00, 0x07, 0x06],
            "{cs:#x}"
        );
    }
    // 0x22 to 0x1017 (u16) and 0x1006 (u32); 0x2F to 0x1029:01 (u8).
    assert_eq!(
        req(&mut d, [0x22, 0x17, 0x10, 0, 50, 0, 0xFF, 0xFF]),
        [0x60, 0x17, 0x10, 0, 0, 0, 0, 0]
    );
    assert_eq!(d.heartbeat_ms(), 50);
    assert_eq!(
        req(&mut d, [0x2F, 0x29, 0x10, 1, 2, 0, 0, 0]),
        [0x60, 0x29, 0x10, 1, 0, 0, 0, 0]
    );
    assert_eq!(d.communication_error_behaviour(), 2);
    assert_eq!(
        req(&mut d, [0x22, 0x06, 0x10, 0, 0xE8, 0x03, 0, 0]),
        [0x60, 0x06, 0x10, 0, 0, 0, 0, 0]
    );
    // Read back: 0x4B (2 bytes) and 0x43 (4 bytes); strings: 0x41 + size.
    assert_eq!(
        req(&mut d, [0x40, 0x17, 0x10, 0, 0, 0, 0, 0]),
        [0x4B, 0x17, 0x10, 0, 50, 0, 0, 0]
    );
    assert_eq!(
        req(&mut d, [0x40, 0x06, 0x10, 0, 0, 0, 0, 0]),
        [0x43, 0x06, 0x10, 0, 0xE8, 0x03, 0, 0]
    );
    assert_eq!(
        req(&mut d, [0x40, 0x09, 0x10, 0, 0, 0, 0, 0]),
        [0x41, 0x09, 0x10, 0, 13, 0, 0, 0]
    );
    // "simulated 1.0": 000 0 000 0 "simulat", 000 1 101 1 "ed 1.0"... with
    // n = 1 (6 bytes) and c = 1: 0x13.
    assert_eq!(
        req(&mut d, [0x60, 0, 0, 0, 0, 0, 0, 0]),
        [0x00, b's', b'i', b'm', b'u', b'l', b'a', b't']
    );
    assert_eq!(
        req(&mut d, [0x70, 0, 0, 0, 0, 0, 0, 0]),
        [0x13, b'e', b'd', b' ', b'1', b'.', b'0', 0]
    );
    // 0x1019 only while 0x1006 is 0 (CiA 301): 0x08000022; 1 is refused.
    assert_eq!(
        req(&mut d, [0x2F, 0x19, 0x10, 0, 240, 0, 0, 0]),
        [0x80, 0x19, 0x10, 0, 0x22, 0x00, 0x00, 0x08]
    );
    assert_eq!(
        req(&mut d, [0x23, 0x06, 0x10, 0, 0, 0, 0, 0]),
        [0x60, 0x06, 0x10, 0, 0, 0, 0, 0]
    );
    assert_eq!(
        req(&mut d, [0x2F, 0x19, 0x10, 0, 1, 0, 0, 0]),
        [0x80, 0x19, 0x10, 0, 0x30, 0x00, 0x09, 0x06]
    );
    assert_eq!(
        req(&mut d, [0x2F, 0x19, 0x10, 0, 240, 0, 0, 0]),
        [0x60, 0x19, 0x10, 0, 0, 0, 0, 0]
    );
}

/// The answer CiA 301 gives an idle server to command byte `cs` (the
/// other bytes: index `0x2101`, sub 0, data `[1, 2, 3, 4]`), written from
/// the command specifier table, not from the code.
fn idle_oracle(cs: u8) -> Option<[u8; 8]> {
    let abort_at = |code: u32, a: [u8; 3]| {
        let c = code.to_le_bytes();
        Some([0x80, a[0], a[1], a[2], c[0], c[1], c[2], c[3]])
    };
    let word = [0x01, 0x21, 0x00];
    match cs >> 5 {
        // Download segment, upload segment request: no transfer.
        0 | 3 => abort_at(0x0504_0001, [0, 0, 0]),
        1 => {
            let e = cs & 0x02 != 0;
            let s = cs & 0x01 != 0;
            let n = (cs >> 2) & 0x3;
            match (e, s) {
                // Expedited without size: the u16 takes 2 of the 4 bytes.
                (true, false) => Some([0x60, 0x01, 0x21, 0, 0, 0, 0, 0]),
                (true, true) if n == 2 => Some([0x60, 0x01, 0x21, 0, 0, 0, 0, 0]),
                (true, true) => abort_at(0x0607_0010, word),
                // Segmented with size 0x04030201: not a u16.
                (false, true) => abort_at(0x0607_0010, word),
                // Segmented without size: may begin.
                (false, false) => Some([0x60, 0x01, 0x21, 0, 0, 0, 0, 0]),
            }
        }
        // Initiate upload: the u16 (written by no request yet: 0) expedited,
        // e = 1, s = 1, n = 2: 0x4B.
        2 => Some([0x4B, 0x01, 0x21, 0, 0, 0, 0, 0]),
        // Abort: silence.
        4 => None,
        // Block download, block upload, ccs 7.
        _ => abort_at(0x0504_0001, word),
    }
}

#[test]
fn every_command_byte_against_an_idle_server() {
    for cs in 0..=255u8 {
        let mut store = Store::default();
        let mut s = Server::default();
        let got = serve(&mut s, &mut store, [cs, 0x01, 0x21, 0, 1, 2, 3, 4], 0);
        assert_eq!(got, idle_oracle(cs), "command byte {cs:#04x}");
        // Exactly the accepted expedited writes wrote.
        let wrote = got.is_some_and(|g| g[0] == 0x60) && cs & 0x02 != 0;
        assert_eq!(store.writes, wrote as usize, "{cs:#04x}");
        // After an expedited or refused request the server is idle again;
        // only 0x20 (segmented, no size) leaves a download open.
        let open = cs >> 5 == 1 && cs & 0x03 == 0;
        assert_eq!(s.transfer().is_some(), open, "{cs:#04x}");
    }
}

/// Every command byte in the middle of a segmented upload and of a
/// segmented download: the expected segment goes on, an abort ends the
/// transfer silently, anything else is `0x05040001` (or `0x05030000` for
/// the right segment kind with the wrong toggle) and ends it.
#[test]
fn every_command_byte_in_the_middle_of_a_transfer() {
    for cs in 0..=255u8 {
        for upload in [true, false] {
            let mut store = Store {
                domain: (0..40).collect(),
                ..Store::default()
            };
            let mut s = Server::default();
            // Open the transfer and move it on by one segment (toggle now 1).
            let (open, step) = if upload {
                (
                    [0x40, 0x00, 0x21, 0, 0, 0, 0, 0],
                    [0x60, 0, 0, 0, 0, 0, 0, 0],
                )
            } else {
                (
                    [0x21, 0x00, 0x21, 0, 40, 0, 0, 0],
                    [0x00, 1, 2, 3, 4, 5, 6, 7],
                )
            };
            assert!(serve(&mut s, &mut store, open, 0).is_some());
            assert!(serve(&mut s, &mut store, step, 0).is_some());
            let frame = [cs, 0x00, 0x21, 0, 0, 0, 0, 0];
            let got = serve(&mut s, &mut store, frame, 0);
            let at = |code: u32| {
                let c = code.to_le_bytes();
                Some([0x80, 0x00, 0x21, 0, c[0], c[1], c[2], c[3]])
            };
            let toggle = cs & 0x10 != 0;
            let want = match (cs >> 5, upload) {
                (4, _) => None,
                (3, true) if toggle => Some([0x10, 7, 8, 9, 10, 11, 12, 13]),
                // 7 - n more bytes: if c, the data ends short of 40.
                (0, false) if toggle && cs & 0x01 != 0 => at(0x0607_0013),
                (0, false) if toggle => Some([0x30, 0, 0, 0, 0, 0, 0, 0]),
                (3, true) | (0, false) => at(0x0503_0000),
                _ => at(0x0504_0001),
            };
            assert_eq!(
                got,
                want,
                "{cs:#04x} during {}",
                if upload { "upload" } else { "download" }
            );
            let goes_on = matches!(want, Some([0x10, ..]) | Some([0x30, ..]));
            assert_eq!(s.transfer().is_some(), goes_on, "{cs:#04x}");
            // Nothing was written by a broken transfer.
            assert_eq!(store.writes, 0);
        }
    }
}

#[test]
fn toggle_length_timeout_and_buffer_rules() {
    let mut store = Store::default();
    let mut s = Server::default();
    let abort = |a: [u8; 3], code: u32| {
        let c = code.to_le_bytes();
        Some([0x80, a[0], a[1], a[2], c[0], c[1], c[2], c[3]])
    };
    let dom = [0x00, 0x21, 0x00];
    // Download size 10: first segment with t = 1 is a toggle error.
    assert!(serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 10, 0, 0, 0], 0).is_some());
    assert_eq!(
        serve(&mut s, &mut store, [0x10, 1, 2, 3, 4, 5, 6, 7], 0),
        abort(dom, 0x0503_0000)
    );
    // Two full segments (14 bytes) against a size of 10: too long.
    assert!(serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 10, 0, 0, 0], 0).is_some());
    assert_eq!(
        serve(&mut s, &mut store, [0x00, 1, 2, 3, 4, 5, 6, 7], 0),
        Some([0x20, 0, 0, 0, 0, 0, 0, 0])
    );
    assert_eq!(
        serve(&mut s, &mut store, [0x11, 1, 2, 3, 4, 5, 6, 7], 0),
        abort(dom, 0x0607_0012)
    );
    // Size 10, 7 + 1 bytes and last: too short.
    assert!(serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 10, 0, 0, 0], 0).is_some());
    assert!(serve(&mut s, &mut store, [0x00, 1, 2, 3, 4, 5, 6, 7], 0).is_some());
    assert_eq!(
        serve(&mut s, &mut store, [0x1D, 9, 0, 0, 0, 0, 0, 0], 0),
        abort(dom, 0x0607_0013)
    );
    // A size beyond the buffer (512): too long at once.
    assert_eq!(
        serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 0x01, 0x02, 0, 0], 0),
        abort(dom, 0x0607_0012)
    );
    // Without size: more than 512 bytes is too long.
    assert!(serve(&mut s, &mut store, [0x20, 0, 0x21, 0, 0, 0, 0, 0], 0).is_some());
    let mut toggle = false;
    let mut last = None;
    for _ in 0..74 {
        let r = serve(
            &mut s,
            &mut store,
            [(toggle as u8) << 4, 1, 1, 1, 1, 1, 1, 1],
            0,
        );
        toggle = !toggle;
        last = r;
        if r.is_some_and(|r| r[0] == 0x80) {
            break;
        }
    }
    assert_eq!(
        last,
        abort(dom, 0x0607_0012),
        "73 segments = 511 bytes, the 74th overflows"
    );
    // An upload longer than the buffer: general error.
    assert_eq!(
        serve(&mut s, &mut store, [0x40, 0x02, 0x21, 0, 0, 0, 0, 0], 0),
        abort([0x02, 0x21, 0], 0x0800_0000)
    );
    // Timeout: an open transfer idle for longer than the timeout.
    assert!(serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 10, 0, 0, 0], 5).is_some());
    assert_eq!(s.poll(5 + DEFAULT_TIMEOUT_US), None);
    assert_eq!(
        s.poll(6 + DEFAULT_TIMEOUT_US).map(|r| r.bytes()),
        abort(dom, 0x0504_0000)
    );
    assert!(s.transfer().is_none());
    assert_eq!(s.poll(u64::MAX), None, "idle: nothing to time out");
    // An abort from the client ends a transfer without an answer.
    assert!(serve(&mut s, &mut store, [0x40, 0x02, 0x21, 0, 0, 0, 0, 0], 0).is_some());
    assert!(serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 10, 0, 0, 0], 0).is_some());
    assert_eq!(
        serve(&mut s, &mut store, [0x80, 0, 0x21, 0, 0, 0, 4, 5], 0),
        None
    );
    assert!(s.transfer().is_none());
    // A frame of the wrong length: 0x05040001, mid-transfer at its object.
    assert!(serve(&mut s, &mut store, [0x21, 0, 0x21, 0, 10, 0, 0, 0], 0).is_some());
    assert_eq!(
        s.on_malformed(&[0x00, 1, 2]).bytes(),
        abort(dom, 0x0504_0001).unwrap()
    );
    assert_eq!(store.writes, 0);
}

#[test]
fn the_client_checks_the_server() {
    let node = n(3);
    let resp = |bytes: [u8; 8]| CanFrame::standard(0x583, &bytes).unwrap();
    let a = ObjectAddress::new(0x1008, 0);
    let sent_abort = |s: &Step<CanFrame>| s.frame.map(|f| f.data().to_vec());
    let ab = |code: u32| {
        let c = code.to_le_bytes();
        Some(std::vec![0x80, 0x08, 0x10, 0, c[0], c[1], c[2], c[3]])
    };
    // Toggle error in an upload.
    let mut c = SdoClient::<16>::new(node, 1000);
    let _: CanFrame = c.upload(a, 0).unwrap();
    let s = c.on_frame(&resp([0x41, 0x08, 0x10, 0, 10, 0, 0, 0]), 0);
    assert_eq!(s.frame.unwrap().data(), &[0x60, 0, 0, 0, 0, 0, 0, 0]);
    let s = c.on_frame(&resp([0x10, 1, 2, 3, 4, 5, 6, 7]), 0);
    assert_eq!(sent_abort(&s), ab(abort::TOGGLE));
    assert_eq!(s.done, Some(Err(SdoError::Protocol(abort::TOGGLE))));
    // Size 10 but 14 bytes; 16-byte buffer but a size of 17.
    let _: CanFrame = c.upload(a, 0).unwrap();
    let _ = c.on_frame(&resp([0x41, 0x08, 0x10, 0, 10, 0, 0, 0]), 0);
    let _ = c.on_frame(&resp([0x00, 1, 2, 3, 4, 5, 6, 7]), 0);
    let s = c.on_frame(&resp([0x11, 1, 2, 3, 4, 5, 6, 7]), 0);
    assert_eq!(sent_abort(&s), ab(abort::LENGTH_TOO_HIGH));
    let _: CanFrame = c.upload(a, 0).unwrap();
    let s = c.on_frame(&resp([0x41, 0x08, 0x10, 0, 17, 0, 0, 0]), 0);
    assert_eq!(sent_abort(&s), ab(abort::OUT_OF_MEMORY));
    // Too short at the last segment.
    let _: CanFrame = c.upload(a, 0).unwrap();
    let _ = c.on_frame(&resp([0x41, 0x08, 0x10, 0, 10, 0, 0, 0]), 0);
    let s = c.on_frame(&resp([0x0D, 1, 0, 0, 0, 0, 0, 0]), 0);
    assert_eq!(sent_abort(&s), ab(abort::LENGTH_TOO_LOW));
    // A server abort ends it without a frame; a garbage answer is aborted.
    let _: CanFrame = c.upload(a, 0).unwrap();
    assert!(matches!(c.upload::<CanFrame>(a, 0), Err(SdoError::Busy)));
    let s = c.on_frame(&resp([0x80, 0x08, 0x10, 0, 0, 0, 2, 6]), 0);
    assert_eq!(
        (s.frame, s.done),
        (None, Some(Err(SdoError::Aborted(0x0602_0000))))
    );
    let _: CanFrame = c.upload(a, 0).unwrap();
    let s = c.on_frame(&resp([0xE0, 0, 0, 0, 0, 0, 0, 0]), 0);
    assert_eq!(sent_abort(&s), ab(abort::BAD_COMMAND));
    // A download answered with an upload segment: command not valid.
    let _: CanFrame = c.download(a, &[1, 2], Mode::Auto, 0).unwrap();
    let s = c.on_frame(&resp([0x00, 1, 2, 3, 4, 5, 6, 7]), 0);
    assert_eq!(sent_abort(&s), ab(abort::BAD_COMMAND));
    // Other nodes' frames and answers for another object are ignored;
    // then the timeout.
    let _: CanFrame = c.upload(a, 10).unwrap();
    let other = CanFrame::standard(0x584, &[0x43, 0x08, 0x10, 0, 1, 0, 0, 0]).unwrap();
    assert_eq!(
        c.on_frame(&other, 20),
        Step {
            frame: None,
            done: None
        }
    );
    let stale = resp([0x43, 0x17, 0x10, 0, 1, 0, 0, 0]);
    assert_eq!(
        c.on_frame(&stale, 20),
        Step {
            frame: None,
            done: None
        }
    );
    assert_eq!(
        c.poll::<CanFrame>(1010),
        Step {
            frame: None,
            done: None
        }
    );
    let s = c.poll::<CanFrame>(1011);
    assert_eq!(sent_abort(&s), ab(abort::TIMEOUT));
    assert_eq!(s.done, Some(Err(SdoError::Timeout)));
    assert!(!c.is_busy());
    // Too long for the buffer.
    assert_eq!(
        c.download::<CanFrame>(a, &[0; 17], Mode::Auto, 0),
        Err(SdoError::TooLong)
    );
    // Expedited data of an upload without size: 4 bytes.
    let _: CanFrame = c.upload(a, 0).unwrap();
    let s = c.on_frame(&resp([0x42, 0x08, 0x10, 0, 9, 8, 7, 6]), 0);
    assert_eq!(s.done, Some(Ok(Outcome::Uploaded(4))));
    assert_eq!(c.data(), &[9, 8, 7, 6]);
    assert!(!SdoData::without_size([0; 4]).size_indicated());
}
