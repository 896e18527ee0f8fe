//! The bus configuration file (TOML, `--bus FILE`; docs/can.md "Bus
//! configuration"): per drive its node id, the identity it must report,
//! its profile (this project's drive or a generic CiA 301 drive), its init
//! SDOs; the master's timeouts and heartbeat periods, and the thresholds of
//! the run-time checks. [`BusConfig::apply`] turns it into the core's
//! [`MasterConfig`]. `can/bus.toml` is the default ([`DEFAULT_BUS_TOML`],
//! built in: a test checks that it gives exactly [`MasterConfig::default`]).

use crate::error::ParamsError;
use serde::Deserialize;
use shoulder_canopen::cob_id::DRIVES;
use shoulder_canopen::cob_id::TPDO1_BASE;
use shoulder_canopen::drive::Identity;
use shoulder_canopen::master::{
    DriveProfile, DriveSetup, InitSdo, InitSdos, MasterConfig, PdoSetup, PdoSetupError,
    MAX_INIT_SDOS,
};
use shoulder_canopen::pdo::PdoScales;
use shoulder_canopen::pdo_map::{map_entry, MAX_ENTRIES};
use shoulder_canopen::sdo::{ObjectAddress, SdoData};
use shoulder_canopen::NodeId;
use std::path::Path;

/// The default bus file, `can/bus.toml` (built in).
pub const DEFAULT_BUS_TOML: &str = include_str!("../../can/bus.toml");

/// The default bus file with `[supervision] stale_cycles = n`: the text a
/// test or an operator writes for a machine that deschedules the drives for
/// longer than the loop's own rule allows (an emulator, a loaded host). The
/// rule itself is unchanged; only its threshold.
pub fn default_bus_toml_with_stale_cycles(n: u8) -> String {
    DEFAULT_BUS_TOML.replacen(
        "[supervision]",
        &format!("[supervision]\nstale_cycles = {n}"),
        1,
    )
}

/// Largest bus file read (bytes).
pub const BUS_MAX_BYTES: u64 = 64 * 1024;

/// A bus configuration file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BusConfig {
    /// The master.
    pub master: MasterSection,
    /// The run-time checks of the drives (optional: the defaults).
    #[serde(default)]
    pub supervision: SupervisionSection,
    /// The drives, actuator 1 first: exactly four.
    pub drive: Vec<DriveSection>,
}

/// `[supervision]`: what the master checks of the drives during the run
/// (docs/reliability.md, "Trust nothing").
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SupervisionSection {
    /// HOLD reported in this many consecutive cycles after setpoints: a
    /// fault (0: never).
    pub hold_cycles: u8,
    /// A force error beyond this (N, 0: not checked) ...
    pub force_error_n: f64,
    /// ... for this long (ms): the drive does not follow its setpoints.
    pub force_error_ms: u16,
    /// One read-back of a safety object every this many cycles (0: none).
    pub readback_every: u16,
    /// No fresh feedback from a drive for this many consecutive cycles: a
    /// fault (1..=255). Absent: the loop's own rule, 10 ms but at least 5
    /// cycles (`shoulder_bus::master_loop::master_config_for_rate`); a
    /// machine that descheduled the drives for longer (an emulator) sets
    /// more.
    pub stale_cycles: Option<u8>,
    /// Level of the missed-cycle budget (each cycle whose feedback is
    /// incomplete at the next SYNC adds the budget's weight, each complete
    /// one takes one off) beyond which the misses are a fault (1..=65535).
    /// Absent: the master's default ([`MasterConfig::missed_limit`]); a
    /// machine that deschedules the drives now and then (an emulator, a
    /// loaded host) sets more.
    pub missed_limit: Option<u16>,
}

impl Default for SupervisionSection {
    fn default() -> Self {
        let m = MasterConfig::default();
        SupervisionSection {
            hold_cycles: m.status_hold_cycles,
            force_error_n: f64::from(m.force_error_raw) * shoulder_canopen::pdo::FORCE_FACTOR_N,
            force_error_ms: m.force_error_ms,
            readback_every: m.readback_every,
            stale_cycles: None,
            missed_limit: None,
        }
    }
}

/// `[master]`: the master's node id, NMT form, timeouts and periods.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MasterSection {
    /// The master's node id (heartbeat `0x700 + node`).
    pub node: u8,
    /// `"broadcast"` (one NMT frame to node 0) or `"addressed"` (one per
    /// drive; other nodes of the bus left alone).
    pub nmt: String,
    /// The master's heartbeat period (ms).
    pub heartbeat_ms: u16,
    /// Heartbeat period written to the drives (`0x1017`, ms).
    pub drive_heartbeat_ms: u16,
    /// Master-heartbeat consumer time written to the drives (`0x1016:01`, ms).
    pub drive_master_timeout_ms: u16,
    /// A drive whose heartbeat is missing this long is lost (ms).
    pub drive_timeout_ms: u16,
    /// Wait for the boot-up messages (ms).
    pub boot_timeout_ms: u32,
    /// Wait for one SDO answer (ms).
    pub sdo_timeout_ms: u16,
    /// Wait for the Operational / Stopped heartbeats (ms).
    pub state_timeout_ms: u16,
    /// Wait for a CiA 408 drive to report ACTIVE in `0x6041` after it was
    /// commanded at bring-up (ms); absent: 200.
    #[serde(default)]
    pub enable_timeout_ms: Option<u16>,
}

/// `[[drive]]`: one drive.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriveSection {
    /// Its node id.
    pub node: u8,
    /// `"shoulder"` (has `0x2000`/`0x2001`) or `"generic"` (CiA 301 only).
    pub profile: String,
    /// Expected vendor id (`0x1018:01`); 0 or absent: not checked.
    #[serde(default)]
    pub vendor_id: u32,
    /// Expected product code (`0x1018:02`); 0 or absent: not checked.
    #[serde(default)]
    pub product_code: u32,
    /// Expected revision (`0x1018:03`); 0 or absent: not read.
    #[serde(default)]
    pub revision: u32,
    /// Expected serial number (`0x1018:04`); 0 or absent: not checked.
    #[serde(default)]
    pub serial: u32,
    /// Init SDOs, written in this order after the master's own writes.
    #[serde(default)]
    pub sdo: Vec<SdoEntry>,
    /// mN per bit of the drive's PDO force signals (`0x2001:01`),
    /// 1..=1000; absent: 100 (0.1 N).
    #[serde(default)]
    pub force_scale_mn: Option<u32>,
    /// nm per bit of the drive's PDO position (`0x2001:02`), 1..=100000;
    /// absent: 1000 (1 µm).
    #[serde(default)]
    pub position_scale_nm: Option<u32>,
    /// `[drive.tpdo]`: the feedback TPDO1 the master configures and
    /// decodes; absent: the drive's power-on layout.
    #[serde(default)]
    pub tpdo: Option<TpdoSection>,
    /// `[drive.rpdo]`: the setpoint RPDO1 the master configures and
    /// encodes the drive's setpoint through; absent: the drive's power-on
    /// layout (its field of the broadcast `0x200`).
    #[serde(default)]
    pub rpdo: Option<RpdoSection>,
}

/// `[drive.rpdo]`: the setpoint RPDO1 (`0x1400`/`0x1600`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RpdoSection {
    /// COB-ID (`0x1400:01`), `0x200..=0x57F`; absent: `0x200`, the
    /// broadcast (then the map places this drive's field among the
    /// others' with dummy entries).
    #[serde(default)]
    pub cob_id: Option<u32>,
    /// Transmission type (`0x1400:02`): 0..=240 (the setpoint acts at the
    /// next SYNC) or 254/255 (on reception); absent: 255.
    #[serde(default)]
    pub transmission: Option<u8>,
    /// The mapped objects, first at bit 0: the force setpoint `0x2002`
    /// (16 bits), optionally the control word `0x6040`, dummies
    /// `0x0002..=0x0007` for other nodes' fields.
    pub map: Vec<MapEntry>,
}

impl RpdoSection {
    /// The master's [`PdoSetup`] of drive `node`'s RPDO, checked
    /// ([`PdoSetup::check_rpdo`]); an error message otherwise.
    pub fn setup(&self, node: NodeId) -> Result<PdoSetup, String> {
        let t = pdo_setup(
            &self.map,
            self.cob_id
                .unwrap_or(u32::from(shoulder_canopen::cob_id::RPDO_SETPOINTS)),
            self.transmission.unwrap_or(0xFF),
        )?;
        t.check_rpdo(node).map_err(|e| match e {
            PdoSetupError::Entry { sub, abort } => {
                let m = &self.map[usize::from(sub) - 1];
                format!(
                    "map entry {sub} (0x{:04X}:{:02X}, {} bits): not a mappable writable \
                     object of that length (the drive would abort 0x{abort:08X})",
                    m.index, m.sub, m.bits
                )
            }
            PdoSetupError::Missing(i) => format!("the map lacks the force setpoint 0x{i:04X}"),
            PdoSetupError::NotSettable(i) => format!(
                "0x{i:04X} mapped: the master fills only the force setpoint 0x2002, the \
                 control word 0x6040 and dummy entries 0x0002..0x0007"
            ),
            PdoSetupError::SetpointBits(b) => {
                format!("0x2002 mapped with {b} bits: the setpoint needs 16")
            }
            PdoSetupError::RpdoCobId(c) => {
                format!("cob_id = 0x{c:X}: must be an 11-bit PDO identifier 0x200..=0x57F")
            }
            PdoSetupError::RpdoTransmission(t) => {
                format!("transmission = {t}: 0..=240 (synchronous) or 254/255 (on reception)")
            }
            other => common_error(other),
        })?;
        Ok(t)
    }
}

/// A [`PdoSetup`] of these entries (at most [`MAX_ENTRIES`]), not checked.
fn pdo_setup(map: &[MapEntry], cob_id: u32, transmission: u8) -> Result<PdoSetup, String> {
    if map.len() > MAX_ENTRIES {
        return Err(format!("{} map entries, at most {MAX_ENTRIES}", map.len()));
    }
    let mut entries = [0u32; MAX_ENTRIES];
    for (slot, e) in entries.iter_mut().zip(map) {
        *slot = map_entry(e.index, e.sub, e.bits);
    }
    Ok(PdoSetup {
        cob_id,
        transmission,
        entries,
        count: map.len() as u8,
    })
}

/// The message of a refusal that both PDO directions share.
fn common_error(e: PdoSetupError) -> String {
    match e {
        PdoSetupError::Count(n) => format!("{n} map entries: 1..={MAX_ENTRIES}"),
        PdoSetupError::TooLong(b) => format!("the map takes {b} bits, at most 64"),
        PdoSetupError::Twice(i) => format!("0x{i:04X} mapped twice"),
        other => format!("{other:?}"),
    }
}

/// `[drive.tpdo]`: the feedback TPDO1 (`0x1800`/`0x1A00`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TpdoSection {
    /// COB-ID (`0x1800:01`); absent: `0x180 + node` (the only one the
    /// master accepts).
    #[serde(default)]
    pub cob_id: Option<u32>,
    /// Transmission type (`0x1800:02`); absent: 1 (every SYNC, the only
    /// one the master accepts).
    #[serde(default)]
    pub transmission: Option<u8>,
    /// The mapped objects, first at bit 0.
    pub map: Vec<MapEntry>,
}

/// One mapping entry: `{ index = 0x2006, sub = 0, bits = 16 }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapEntry {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub sub: u8,
    /// Mapped length in bits.
    pub bits: u8,
}

impl TpdoSection {
    /// The master's [`PdoSetup`] for drive `node`, checked
    /// ([`PdoSetup::check`]); an error message otherwise.
    pub fn setup(&self, node: NodeId) -> Result<PdoSetup, String> {
        let t = pdo_setup(
            &self.map,
            self.cob_id
                .unwrap_or(u32::from(TPDO1_BASE) + u32::from(node.get())),
            self.transmission.unwrap_or(1),
        )?;
        t.check(node).map_err(|e| match e {
            PdoSetupError::Entry { sub, abort } => {
                let m = &self.map[usize::from(sub) - 1];
                format!(
                    "map entry {sub} (0x{:04X}:{:02X}, {} bits): not a mappable readable \
                     object of that length (the drive would abort 0x{abort:08X})",
                    m.index, m.sub, m.bits
                )
            }
            PdoSetupError::Missing(i) => format!(
                "the map lacks 0x{i:04X} (the master needs the counter echo 0x2003, \
                 position 0x2004 and force 0x2006)"
            ),
            PdoSetupError::CobId(c) => format!(
                "cob_id = 0x{c:X}: must be 0x{:X} (0x180 + node)",
                u32::from(TPDO1_BASE) + u32::from(node.get())
            ),
            PdoSetupError::Transmission(t) => {
                format!("transmission = {t}: must be 1 (synchronous, every SYNC)")
            }
            other => common_error(other),
        })?;
        Ok(t)
    }
}

/// One init SDO: `{ index = 0x1029, sub = 1, type = "u8", value = 1 }`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SdoEntry {
    /// Object index.
    pub index: u16,
    /// Sub-index.
    #[serde(default)]
    pub sub: u8,
    /// `u8`, `u16`, `u32`, `i8`, `i16`, `i32`.
    #[serde(rename = "type")]
    pub kind: String,
    /// The value (within the type's range).
    pub value: i64,
}

impl SdoEntry {
    /// The expedited SDO value; an error message when the type is unknown
    /// or the value does not fit it.
    pub fn data(&self) -> Result<SdoData, String> {
        let v = self.value;
        let fits = |lo: i64, hi: i64| {
            if (lo..=hi).contains(&v) {
                Ok(())
            } else {
                Err(format!(
                    "value {v} does not fit type {} ({lo}..={hi})",
                    self.kind
                ))
            }
        };
        Ok(match self.kind.as_str() {
            "u8" => fits(0, 0xFF).map(|_| SdoData::u8(v as u8))?,
            "u16" => fits(0, 0xFFFF).map(|_| SdoData::u16(v as u16))?,
            "u32" => fits(0, 0xFFFF_FFFF).map(|_| SdoData::u32(v as u32))?,
            "i8" => fits(-0x80, 0x7F).map(|_| SdoData::u8(v as i8 as u8))?,
            "i16" => fits(-0x8000, 0x7FFF).map(|_| SdoData::u16(v as i16 as u16))?,
            "i32" => fits(-0x8000_0000, 0x7FFF_FFFF).map(|_| SdoData::u32(v as i32 as u32))?,
            other => {
                return Err(format!(
                    "unknown type {other:?} (u8, u16, u32, i8, i16, i32)"
                ))
            }
        })
    }
}

impl BusConfig {
    /// Reads and checks a bus file.
    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let text = crate::files::read_text(path, "bus configuration", BUS_MAX_BYTES)?;
        Self::parse(&text, path)
    }

    /// The file at `path`, or the built-in default.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, ParamsError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::parse(DEFAULT_BUS_TOML, Path::new("<built-in can/bus.toml>")),
        }
    }

    /// Parses and checks bus text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &Path) -> Result<Self, ParamsError> {
        let c: BusConfig = toml::from_str(text).map_err(|e| ParamsError::Syntax {
            path: origin.to_path_buf(),
            message: crate::files::printable(&crate::one_line(&e.to_string())),
        })?;
        c.master_config(MasterConfig::default())
            .map_err(|message| ParamsError::Value {
                path: origin.to_path_buf(),
                message,
            })?;
        Ok(c)
    }

    /// `base` with everything this file sets: node ids, NMT form,
    /// timeouts, heartbeat periods, each drive's setup. An error message
    /// names the key.
    pub fn master_config(&self, base: MasterConfig) -> Result<MasterConfig, String> {
        let m = &self.master;
        let mut c = base;
        c.node = NodeId::new(m.node)
            .ok_or_else(|| format!("[master] node = {}: must be 1..=127", m.node))?;
        c.nmt_addressed = match m.nmt.as_str() {
            "broadcast" => false,
            "addressed" => true,
            other => {
                return Err(format!(
                    "[master] nmt = {other:?}: \"broadcast\" or \"addressed\""
                ))
            }
        };
        let positive = |name: &str, v: u32| {
            if v == 0 {
                Err(format!("[master] {name} = 0: must be at least 1 ms"))
            } else {
                Ok(())
            }
        };
        positive("heartbeat_ms", m.heartbeat_ms.into())?;
        positive("drive_heartbeat_ms", m.drive_heartbeat_ms.into())?;
        positive("drive_master_timeout_ms", m.drive_master_timeout_ms.into())?;
        positive("drive_timeout_ms", m.drive_timeout_ms.into())?;
        positive("boot_timeout_ms", m.boot_timeout_ms)?;
        positive("sdo_timeout_ms", m.sdo_timeout_ms.into())?;
        positive("state_timeout_ms", m.state_timeout_ms.into())?;
        // A consumer time at or below the producer period trips on the
        // first late heartbeat (CiA 301 §7.2.8.3.2.1 leaves it to the
        // integrator; the usual rule is about 1.5 periods).
        if m.drive_master_timeout_ms <= m.heartbeat_ms {
            return Err(format!(
                "[master] drive_master_timeout_ms = {} must exceed heartbeat_ms = {}",
                m.drive_master_timeout_ms, m.heartbeat_ms
            ));
        }
        if m.drive_timeout_ms <= m.drive_heartbeat_ms {
            return Err(format!(
                "[master] drive_timeout_ms = {} must exceed drive_heartbeat_ms = {}",
                m.drive_timeout_ms, m.drive_heartbeat_ms
            ));
        }
        c.heartbeat_ms = m.heartbeat_ms;
        c.drive_heartbeat_ms = m.drive_heartbeat_ms;
        c.drive_master_timeout_ms = m.drive_master_timeout_ms;
        c.drive_timeout_ms = m.drive_timeout_ms;
        c.boot_timeout_ms = m.boot_timeout_ms;
        c.sdo_timeout_ms = m.sdo_timeout_ms;
        c.state_timeout_ms = m.state_timeout_ms;
        if let Some(t) = m.enable_timeout_ms {
            positive("enable_timeout_ms", t.into())?;
            c.enable_timeout_ms = t;
        }
        let sv = &self.supervision;
        let raw = sv.force_error_n / shoulder_canopen::pdo::FORCE_FACTOR_N;
        if !(raw.is_finite()
            && (0.0..=f64::from(shoulder_canopen::pdo::FORCE_RAW_MAX)).contains(&raw))
        {
            return Err(format!(
                "[supervision] force_error_n = {}: must be 0..=2000 N",
                sv.force_error_n
            ));
        }
        c.status_hold_cycles = sv.hold_cycles;
        c.force_error_raw = raw.round() as u16;
        c.force_error_ms = sv.force_error_ms;
        c.readback_every = sv.readback_every;
        if let Some(n) = sv.stale_cycles {
            if n == 0 {
                return Err("[supervision] stale_cycles = 0: must be 1..=255".into());
            }
            c.stale_cycles = n;
        }
        if let Some(n) = sv.missed_limit {
            if n == 0 {
                return Err("[supervision] missed_limit = 0: must be 1..=65535".into());
            }
            c.missed_limit = n;
        }
        if self.drive.len() != DRIVES {
            return Err(format!(
                "{} [[drive]] tables: the shoulder has exactly {DRIVES} drives",
                self.drive.len()
            ));
        }
        for (i, d) in self.drive.iter().enumerate() {
            let at = format!("[[drive]] {} (node {})", i + 1, d.node);
            // The broadcast setpoint RPDO carries drive n's force at index
            // n - 1, and the drives take theirs by node id: actuator i must
            // be node i (docs/can.md).
            if d.node as usize != i + 1 {
                return Err(format!(
                    "{at}: actuator {} must be node {} (the setpoint RPDO 0x200 carries \
                     each drive's force at its node id)",
                    i + 1,
                    i + 1
                ));
            }
            let node = NodeId::new(d.node).ok_or_else(|| format!("{at}: node must be 1..=127"))?;
            if node == c.node {
                return Err(format!("{at}: the master's node id"));
            }
            c.drives[i] = node;
            let profile = match d.profile.as_str() {
                "shoulder" => DriveProfile::Shoulder,
                "generic" => DriveProfile::Generic,
                other => {
                    return Err(format!(
                        "{at}: profile = {other:?}: \"shoulder\" or \"generic\""
                    ))
                }
            };
            let mut init = InitSdos::EMPTY;
            if d.sdo.len() > MAX_INIT_SDOS {
                return Err(format!(
                    "{at}: {} init SDOs, at most {MAX_INIT_SDOS}",
                    d.sdo.len()
                ));
            }
            for (k, e) in d.sdo.iter().enumerate() {
                let data = e.data().map_err(|m| {
                    format!("{at} sdo {} (0x{:04X}:{:02X}): {m}", k + 1, e.index, e.sub)
                })?;
                let sdo = InitSdo {
                    address: ObjectAddress::new(e.index, e.sub),
                    data,
                };
                init.push(sdo)
                    .map_err(|_| format!("{at}: at most {MAX_INIT_SDOS} init SDOs"))?;
            }
            let def = PdoScales::DEFAULT;
            let force_mn = d.force_scale_mn.unwrap_or(def.force_mn);
            let position_nm = d.position_scale_nm.unwrap_or(def.position_nm);
            if !(1..=1000).contains(&force_mn) {
                return Err(format!(
                    "{at}: force_scale_mn = {force_mn}: must be 1..=1000 (mN per bit)"
                ));
            }
            if !(1..=100_000).contains(&position_nm) {
                return Err(format!(
                    "{at}: position_scale_nm = {position_nm}: must be 1..=100000 (nm per bit)"
                ));
            }
            c.setup[i] = DriveSetup {
                identity: Identity {
                    vendor: d.vendor_id,
                    product: d.product_code,
                    revision: d.revision,
                    serial: d.serial,
                },
                profile,
                init,
                tpdo: match &d.tpdo {
                    Some(t) => Some(
                        t.setup(node)
                            .map_err(|m| format!("{at} [drive.tpdo]: {m}"))?,
                    ),
                    None => None,
                },
                scales: PdoScales {
                    force_mn,
                    position_nm,
                },
                rpdo: match &d.rpdo {
                    Some(r) => Some(
                        r.setup(node)
                            .map_err(|m| format!("{at} [drive.rpdo]: {m}"))?,
                    ),
                    None => None,
                },
            };
        }
        if let Some(k) = c.setpoint_conflict() {
            let name = |n: NodeId| {
                let i = c.drives.iter().position(|&d| d == n).unwrap_or(0);
                let how = match c.setup[i].rpdo {
                    Some(_) => "[drive.rpdo]",
                    None => "power-on layout",
                };
                format!("[[drive]] {} (node {}, {how})", i + 1, n.get())
            };
            return Err(format!(
                "{} and {}: their setpoint fields overlap in the frame 0x{:03X} (drives \
                 sharing a COB-ID need dummy entries for each other's fields)",
                name(k.other),
                name(k.node),
                k.cob_id
            ));
        }
        Ok(c)
    }

    /// Sets everything of this file in `config` (a configuration the file
    /// was checked against at parsing, so this cannot fail: on the
    /// impossible error `config` is left unchanged).
    pub fn apply(&self, config: &mut MasterConfig) {
        if let Ok(c) = self.master_config(*config) {
            *config = c;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<BusConfig, String> {
        BusConfig::parse(s, Path::new("t.toml")).map_err(|e| e.to_string())
    }

    /// The checked-in default gives exactly the master's defaults: the
    /// built-in configuration and `can/bus.toml` are one.
    #[test]
    fn default_file_is_the_default_master_config() {
        let c = BusConfig::load_or_default(None).expect("default parses");
        let m = c.master_config(MasterConfig::default()).expect("valid");
        assert_eq!(m, MasterConfig::default());
        let on_disk =
            std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../can/bus.toml"))
                .expect("can/bus.toml");
        assert_eq!(on_disk, DEFAULT_BUS_TOML);
    }

    #[test]
    fn sdo_values_encode_little_endian_within_their_type() {
        let e = |kind: &str, value: i64| SdoEntry {
            index: 0x2000,
            sub: 0,
            kind: kind.into(),
            value,
        };
        assert_eq!(e("u16", 12000).data().unwrap().bytes(), &[0xE0, 0x2E]);
        assert_eq!(e("i16", -2).data().unwrap().bytes(), &[0xFE, 0xFF]);
        assert_eq!(
            e("i32", -0x8000_0000).data().unwrap().bytes(),
            &[0, 0, 0, 0x80]
        );
        assert_eq!(e("u32", 0xFFFF_FFFF).data().unwrap().as_u32(), 0xFFFF_FFFF);
        assert!(e("u8", 256).data().is_err());
        assert!(e("i8", -129).data().is_err());
        assert!(e("u32", -1).data().is_err());
        assert!(e("f32", 1).data().is_err());
    }

    #[test]
    fn the_default_with_a_stale_rule_parses_to_that_rule_and_nothing_else() {
        for n in [1u8, 10, 25, 255] {
            let text = default_bus_toml_with_stale_cycles(n);
            let c = parse(&text).unwrap();
            assert_eq!(c.supervision.stale_cycles, Some(n));
            let m = c.master_config(MasterConfig::default()).unwrap();
            assert_eq!(m.stale_cycles, n);
            // Everything else as the default file says.
            let mut d = parse(DEFAULT_BUS_TOML).unwrap();
            assert_eq!(d.supervision.stale_cycles, None);
            d.supervision.stale_cycles = Some(n);
            assert_eq!(c, d);
        }
        // 0 is refused by the file's own check.
        assert!(parse(&default_bus_toml_with_stale_cycles(0)).is_err());
    }

    #[test]
    fn missed_limit_reaches_the_master_and_zero_is_refused() {
        let text = |v: &str| {
            DEFAULT_BUS_TOML.replacen(
                "[supervision]",
                &format!("[supervision]\nmissed_limit = {v}"),
                1,
            )
        };
        let base = MasterConfig::default();
        let absent = parse(DEFAULT_BUS_TOML)
            .unwrap()
            .master_config(base)
            .unwrap();
        assert_eq!(absent.missed_limit, base.missed_limit);
        for n in [1u16, 200, 65535] {
            let m = parse(&text(&n.to_string()))
                .unwrap()
                .master_config(base)
                .unwrap();
            assert_eq!(m.missed_limit, n);
            assert_eq!(m.stale_cycles, base.stale_cycles);
        }
        for bad in ["0", "-1", "65536", "1.5", "\"x\""] {
            let e = parse(&text(bad)).unwrap_err();
            assert!(e.contains("missed_limit"), "{bad}: {e}");
        }
    }

    #[test]
    fn a_generic_drive_with_init_sdos_and_identity() {
        let text = DEFAULT_BUS_TOML.replacen(
            "profile = \"shoulder\"",
            "profile = \"generic\"\nrevision = 0x00010000\nsdo = [ { index = 0x1029, sub = 1, type = \"u8\", value = 1 } ]",
            1,
        );
        let m = parse(&text)
            .unwrap()
            .master_config(MasterConfig::default())
            .unwrap();
        assert_eq!(m.setup[0].profile, DriveProfile::Generic);
        assert_eq!(m.setup[0].identity.revision, 0x0001_0000);
        assert_eq!(m.setup[0].init.as_slice().len(), 1);
        assert_eq!(
            m.setup[0].init.as_slice()[0].address,
            ObjectAddress::new(0x1029, 1)
        );
        assert_eq!(m.setup[1], MasterConfig::default().setup[1]);
    }

    #[test]
    fn bad_files_name_the_key() {
        let bad = [
            ("node = 127", "node = 0", "[master] node"),
            ("nmt = \"broadcast\"", "nmt = \"loud\"", "nmt"),
            (
                "sdo_timeout_ms = 100",
                "sdo_timeout_ms = 0",
                "sdo_timeout_ms",
            ),
            (
                "drive_master_timeout_ms = 150",
                "drive_master_timeout_ms = 50",
                "drive_master_timeout_ms",
            ),
            ("profile = \"shoulder\"", "profile = \"other\"", "profile"),
            ("node = 2", "node = 3", "actuator 2 must be node 2"),
            (
                "profile = \"shoulder\"",
                "profile = \"shoulder\"\nsdo = [ { index = 0x2000, type = \"u8\", value = 300 } ]",
                "does not fit",
            ),
            (
                "profile = \"shoulder\"",
                "profile = \"shoulder\"\ncolour = 1",
                "unknown field",
            ),
        ];
        for (from, to, want) in bad {
            let text = DEFAULT_BUS_TOML.replacen(from, to, 1);
            assert_ne!(text, DEFAULT_BUS_TOML, "{from}");
            let e = parse(&text).expect_err(to);
            assert!(e.contains(want), "{to}: {e}");
        }
        let three = DEFAULT_BUS_TOML
            .rsplit_once("[[drive]]")
            .unwrap()
            .0
            .to_string();
        assert!(parse(&three).unwrap_err().contains("exactly 4"));
    }

    const TPDO: &str = "[drive.tpdo]\nmap = [ { index = 0x2006, bits = 16 }, \
        { index = 0x2004, bits = 32 }, { index = 0x2003, bits = 8 } ]\n";

    /// The second drive's table with `tpdo` appended.
    fn with_tpdo(tpdo: &str) -> String {
        let at = "[[drive]]\nnode = 3";
        assert!(DEFAULT_BUS_TOML.contains(at));
        DEFAULT_BUS_TOML.replacen(at, &format!("{tpdo}\n{at}"), 1)
    }

    #[test]
    fn a_tpdo_description_gives_the_mapping_entries() {
        let m = parse(&with_tpdo(TPDO))
            .unwrap()
            .master_config(MasterConfig::default())
            .unwrap();
        let t = m.setup[1].tpdo.expect("drive 2 re-mapped");
        // CiA 301 §7.5.2.36: index << 16 | sub << 8 | bits.
        assert_eq!(t.mapped(), &[0x2006_0010, 0x2004_0020, 0x2003_0008]);
        assert_eq!((t.cob_id, t.transmission), (0x182, 1));
        assert_eq!(m.setup[0].tpdo, None);
        assert_eq!(m.setup[2], MasterConfig::default().setup[2]);
    }

    #[test]
    fn bad_tpdo_descriptions_are_refused_naming_the_drive() {
        let bad = [
            ("{ index = 0x2004, bits = 32 }, ", "", "lacks 0x2004"),
            ("{ index = 0x2006, bits = 16 }, ", "", "lacks 0x2006"),
            (", { index = 0x2003, bits = 8 }", "", "lacks 0x2003"),
            ("bits = 32", "bits = 33", "map entry 2 (0x2004:00, 33 bits)"),
            (
                "0x2004, bits = 32",
                "0x1017, bits = 16",
                "map entry 2 (0x1017:00",
            ),
            (
                "map =",
                "cob_id = 0x185\nmap =",
                "cob_id = 0x185: must be 0x182",
            ),
            ("map =", "transmission = 254\nmap =", "transmission = 254"),
            ("map =", "colour = 1\nmap =", "unknown field"),
        ];
        for (from, to, want) in bad {
            let tpdo = TPDO.replacen(from, to, 1);
            assert_ne!(tpdo, TPDO, "{from}");
            let e = parse(&with_tpdo(&tpdo)).expect_err(to);
            assert!(e.contains(want), "{to}: {e}");
            if !want.contains("unknown") {
                assert!(e.contains("[[drive]] 2 (node 2) [drive.tpdo]"), "{e}");
            }
        }
    }

    /// Drive 2's setpoint alone on `0x202`.
    const RPDO: &str = "[drive.rpdo]\ncob_id = 0x202\nmap = [ { index = 0x2002, bits = 16 } ]\n";

    #[test]
    fn an_rpdo_description_gives_the_mapping_entries() {
        let m = parse(&with_tpdo(RPDO))
            .unwrap()
            .master_config(MasterConfig::default())
            .unwrap();
        let r = m.setup[1].rpdo.expect("drive 2 re-mapped");
        // CiA 301 §7.5.2.36: index << 16 | sub << 8 | bits.
        assert_eq!(r.mapped(), &[0x2002_0010]);
        assert_eq!((r.cob_id, r.transmission), (0x202, 0xFF));
        assert_eq!(m.setup[0].rpdo, None);
        assert_eq!(m.setup[1].tpdo, None);
        // Its field of the broadcast after a dummy (INTEGER16 = 0x0003).
        let shared = "[drive.rpdo]\ntransmission = 0\nmap = [ { index = 0x0003, bits = 16 }, \
            { index = 0x2002, bits = 16 } ]\n";
        let m = parse(&with_tpdo(shared))
            .unwrap()
            .master_config(MasterConfig::default())
            .unwrap();
        let r = m.setup[1].rpdo.unwrap();
        assert_eq!(r.mapped(), &[0x0003_0010, 0x2002_0010]);
        assert_eq!((r.cob_id, r.transmission), (0x200, 0));
        // The control word in bits 48..63 of the broadcast: drive 4's field.
        let e = parse(&with_tpdo(&shared.replace(
            "bits = 16 } ]",
            "bits = 16 }, { index = 0x0003, bits = 16 }, { index = 0x6040, bits = 16 } ]",
        )))
        .unwrap_err();
        assert!(
            e.contains(
                "[[drive]] 2 (node 2, [drive.rpdo]) and [[drive]] 4 (node 4, power-on layout): \
                 their setpoint fields overlap in the frame 0x200"
            ),
            "{e}"
        );
    }

    #[test]
    fn bad_rpdo_descriptions_are_refused_naming_the_drive() {
        let bad = [
            (
                "0x2002, bits = 16",
                "0x2002, bits = 12",
                "0x2002 mapped with 12 bits",
            ),
            (
                "0x2002, bits = 16",
                "0x0003, bits = 16",
                "lacks the force setpoint 0x2002",
            ),
            (
                "0x2002, bits = 16",
                "0x2006, bits = 16",
                "map entry 1 (0x2006:00",
            ),
            (
                "0x2002, bits = 16",
                "0x6394, sub = 1, bits = 16",
                "map entry 1 (0x6394:01",
            ),
            ("cob_id = 0x202", "cob_id = 0x182", "cob_id = 0x182"),
            ("cob_id = 0x202", "cob_id = 0x602", "cob_id = 0x602"),
            (
                "cob_id = 0x202",
                "cob_id = 0x202\ntransmission = 250",
                "transmission = 250",
            ),
            (
                "{ index = 0x2002, bits = 16 }",
                "{ index = 0x2002, bits = 16 }, { index = 0x2002, bits = 16 }",
                "0x2002 mapped twice",
            ),
            // Drive 2 on the broadcast with its field at bits 0..15: drive 1's.
            (
                "cob_id = 0x202",
                "cob_id = 0x200",
                "[[drive]] 1 (node 1, power-on layout) and [[drive]] 2 (node 2, [drive.rpdo]): \
                 their setpoint fields overlap in the frame 0x200",
            ),
        ];
        for (from, to, want) in bad {
            let rpdo = RPDO.replacen(from, to, 1);
            assert_ne!(rpdo, RPDO, "{from}");
            let e = parse(&with_tpdo(&rpdo)).expect_err(to);
            assert!(e.contains(want), "{to}: {e}");
            assert!(e.contains("[[drive]] 2 (node 2"), "{e}");
        }
    }
}
