//! The SDOs of the CiA 301 TPDO re-mapping (§7.5.2.35-38) the master
//! runs at bring-up for a drive with a [`super::DriveSetup::tpdo`].

use super::{pdo_map, MasterFault, NodeId, ObjectAddress, PdoSetup, SdoData, SdoRequest};

/// One SDO of the TPDO re-mapping ([`super::DriveSetup::tpdo`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum PdoStep {
    /// `0x1800:01` = COB-ID | bit 31 (not valid).
    Disable,
    /// `0x1A00:00` = 0.
    ClearCount,
    /// `0x1A00:k` = entry `k`.
    Entry(u8),
    /// `0x1A00:00` = the number of entries.
    SetCount,
    /// `0x1800:02` = the transmission type.
    Transmission,
    /// `0x1800:01` = COB-ID (valid).
    Enable,
    /// Read `0x1A00:00`.
    ReadCount,
    /// Read `0x1A00:k`.
    ReadEntry(u8),
}

/// The TPDO1 communication and mapping objects.
const TPDO_COMM: u16 = 0x1800;
const TPDO_MAP: u16 = 0x1A00;

/// The request of a re-mapping step, and the value a read must return.
pub(super) fn pdo_request(t: &PdoSetup, p: PdoStep) -> (SdoRequest, u32) {
    let entry = |k: u8| {
        t.mapped()
            .get(usize::from(k).wrapping_sub(1))
            .copied()
            .unwrap_or(0)
    };
    let down = |i, s, d| (SdoRequest::Download(ObjectAddress::new(i, s), d), 0);
    let up = |s: u8, v| (SdoRequest::Upload(ObjectAddress::new(TPDO_MAP, s)), v);
    match p {
        PdoStep::Disable => down(
            TPDO_COMM,
            1,
            SdoData::u32(t.cob_id | pdo_map::COB_ID_INVALID),
        ),
        PdoStep::ClearCount => down(TPDO_MAP, 0, SdoData::u8(0)),
        PdoStep::Entry(k) => down(TPDO_MAP, k, SdoData::u32(entry(k))),
        PdoStep::SetCount => down(TPDO_MAP, 0, SdoData::u8(t.count)),
        PdoStep::Transmission => down(TPDO_COMM, 2, SdoData::u8(t.transmission)),
        PdoStep::Enable => down(TPDO_COMM, 1, SdoData::u32(t.cob_id)),
        PdoStep::ReadCount => up(0, u32::from(t.count)),
        PdoStep::ReadEntry(k) => up(k, entry(k)),
    }
}

/// The re-mapping of `t`, in order. CiA 301 §7.5.2.35-38: make the PDO
/// not valid, empty the mapping, write the entries, then their number;
/// the transmission type; valid again. Then read the mapping back.
pub(super) fn steps(t: &PdoSetup) -> impl Iterator<Item = PdoStep> {
    let n = t.mapped().len() as u8;
    [PdoStep::Disable, PdoStep::ClearCount]
        .into_iter()
        .chain((1..=n).map(PdoStep::Entry))
        .chain([
            PdoStep::SetCount,
            PdoStep::Transmission,
            PdoStep::Enable,
            PdoStep::ReadCount,
        ])
        .chain((1..=n).map(PdoStep::ReadEntry))
}

/// The fault when `read`, the answer of read step `p`, is not what was
/// written.
pub(super) fn check(t: &PdoSetup, p: PdoStep, node: NodeId, read: u32) -> Option<MasterFault> {
    let (req, expected) = pdo_request(t, p);
    let address = req.address()?;
    (read != expected).then_some(MasterFault::PdoMismatch {
        node,
        address,
        expected,
        read,
    })
}
