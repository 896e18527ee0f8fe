//! The bring-up: each drive's configuration plan, its SDOs, heartbeats, NMT.

use super::*;

/// The configuration steps of drive `d`, in order: entries of the
/// dictionary ([`od`]) and the drive's init SDOs. Identity reads first
/// (vendor, product, revision only when it is checked, serial), then for
/// a [`DriveProfile::Shoulder`] drive the PDO scales (`0x2001`); the
/// heartbeat period, the master-heartbeat consumer time, the force limit
/// (`0x2000`, shoulder only), the communication cycle period; the init
/// SDOs.
pub(super) fn steps(setup: &DriveSetup) -> heapless::Vec<Step, MAX_STEPS> {
    let shoulder = setup.profile == DriveProfile::Shoulder;
    let mut v = heapless::Vec::new();
    let mut add = |s: Step| {
        // MAX_STEPS holds every step of the longest plan.
        let _ = v.push(s);
    };
    add(Step::Read(&od::VENDOR_ID));
    add(Step::Read(&od::PRODUCT_CODE));
    if setup.identity.revision != 0 {
        add(Step::Read(&od::REVISION));
    }
    add(Step::Read(&od::SERIAL));
    add(Step::ErrorRegister);
    if shoulder {
        add(Step::Check(&od::FORCE_SCALE));
        add(Step::Check(&od::POSITION_SCALE));
    }
    add(Step::Write(&od::HEARTBEAT_PERIOD));
    add(Step::Write(&od::CONSUMER_HEARTBEAT));
    if shoulder {
        add(Step::Write(&od::FORCE_LIMIT));
    }
    add(Step::Write(&od::CYCLE_PERIOD));
    for k in 0..setup.init.as_slice().len() {
        add(Step::Init(k));
    }
    if let Some(t) = &setup.tpdo {
        remap::steps(t).for_each(|p| add(Step::Pdo(Which::Tpdo, p)));
    }
    if let Some(t) = &setup.rpdo {
        remap::steps(t).for_each(|p| add(Step::Pdo(Which::Rpdo, p)));
    }
    if shoulder {
        enable::STEPS.iter().for_each(|&e| add(Step::Enable(e)));
    }
    v
}

/// Most steps of one drive's plan ([`steps`]).
const MAX_STEPS: usize = 11 + MAX_INIT_SDOS + 2 * (6 + 2 * pdo_map::MAX_ENTRIES) + 6;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Step {
    /// Read the entry and keep it (the identity), checked against the
    /// configured identity where that is not 0.
    Read(&'static OdEntry),
    /// Read a `const` entry and require the dictionary's value (the PDO
    /// scales: the drive's codec must be the master's).
    Check(&'static OdEntry),
    /// Write the configured value ([`Master::configured`]).
    Write(&'static OdEntry),
    /// Write init SDO `k` of the drive's [`DriveSetup::init`].
    Init(usize),
    /// Read the error register `0x1001`: it must be 0.
    ErrorRegister,
    /// A step of the CiA 408 enabling (a shoulder drive).
    Enable(enable::Enable),
    /// A step of the TPDO or RPDO re-mapping ([`DriveSetup::tpdo`],
    /// [`DriveSetup::rpdo`]).
    Pdo(Which, PdoStep),
}

impl Master {
    pub(super) fn current_step(&self) -> Option<Step> {
        let (d, s) = self.step;
        steps(self.config.setup.get(d)?).get(s).copied()
    }

    pub(super) fn sdo_request(&self) -> Option<(NodeId, SdoRequest)> {
        let (d, _) = self.step;
        let node = *self.config.drives.get(d)?;
        let req = match self.current_step()? {
            Step::Read(e) | Step::Check(e) => SdoRequest::Upload(e.address()),
            Step::Write(e) => {
                // Within the entry's range: the drive would refuse more.
                let v = e.saturate(self.configured(e)?);
                SdoRequest::Download(e.address(), e.encode(v)?)
            }
            Step::Init(k) => {
                let sdo = self.config.setup.get(d)?.init.as_slice().get(k)?;
                SdoRequest::Download(sdo.address, sdo.data)
            }
            Step::Pdo(w, p) => pdo_request(self.config.setup.get(d)?.pdo(w)?, w, p).0,
            Step::ErrorRegister => SdoRequest::Upload(od::ERROR_REGISTER.address()),
            Step::Enable(e) => self.enable_request(d, e),
        };
        Some((node, req))
    }

    /// The value this master writes to an entry at bring-up.
    pub(super) fn configured(&self, e: &OdEntry) -> Option<i64> {
        let c = &self.config;
        Some(match e.address() {
            object::HEARTBEAT_PERIOD => c.drive_heartbeat_ms.into(),
            object::CONSUMER_HEARTBEAT => {
                od::consumer_heartbeat(c.node, c.drive_master_timeout_ms).into()
            }
            object::FORCE_LIMIT => c.force_limit_raw.into(),
            object::CYCLE_PERIOD => c.cycle_period_us.into(),
            _ => return None,
        })
    }

    pub(super) fn on_heartbeat(&mut self, i: usize, hb: Heartbeat, now_us: u64) -> MasterEvent {
        self.consumers[i].on_heartbeat(&hb, now_us);
        let bit = 1u8 << i;
        match (self.phase, hb.state) {
            (Phase::Booting, NmtState::BootUp) => {
                self.present |= bit;
                if self.present == ALL {
                    self.step = (0, 0);
                    self.sdo_sent_us = None;
                    return self.set_phase(Phase::Configuring, now_us);
                }
            }
            (Phase::Starting, NmtState::Operational) | (Phase::Stopping, NmtState::Stopped) => {
                self.present |= bit;
                if self.present == ALL {
                    let next = if self.phase == Phase::Starting {
                        Phase::Operational
                    } else {
                        Phase::Stopped
                    };
                    return self.set_phase(next, now_us);
                }
            }
            (Phase::Operational, s) if s != NmtState::Operational => {
                let fault = MasterFault::DriveLeftOperational {
                    node: hb.node,
                    state: s,
                };
                return self.raise(fault, now_us);
            }
            _ => {}
        }
        MasterEvent::None
    }

    pub(super) fn on_sdo(&mut self, i: usize, resp: SdoResponse, now_us: u64) -> MasterEvent {
        if self.phase == Phase::Operational {
            if let Some(ev) = self.on_readback(i, &resp, now_us) {
                return ev;
            }
        }
        if self.phase != Phase::Configuring || self.step.0 != i || self.sdo_sent_us.is_none() {
            self.stats.tool_sdo_responses += 1;
            return MasterEvent::None;
        }
        let Some((node, req)) = self.sdo_request() else {
            return MasterEvent::None;
        };
        let expected = req.address();
        if resp.address() != expected {
            self.stats.tool_sdo_responses += 1;
            return MasterEvent::None;
        }
        match resp {
            SdoResponse::Abort(address, code) => {
                let f = MasterFault::SdoAbort {
                    node,
                    address,
                    code,
                };
                return self.bring_up_fault(f, now_us);
            }
            SdoResponse::Upload(address, data) => {
                let v = data.as_u32();
                let want = self.config.setup[i].identity;
                let step = self.current_step();
                let id = &mut self.identities[i];
                let bad = match step {
                    Some(Step::Read(e)) => {
                        let expected = match e.address() {
                            object::VENDOR_ID => {
                                id.vendor = v;
                                want.vendor
                            }
                            object::PRODUCT_CODE => {
                                id.product = v;
                                want.product
                            }
                            object::REVISION => {
                                id.revision = v;
                                want.revision
                            }
                            object::SERIAL => {
                                id.serial = v;
                                want.serial
                            }
                            _ => 0,
                        };
                        (expected != 0 && v != expected).then_some(MasterFault::IdentityMismatch {
                            node,
                            address,
                            expected,
                            read: v,
                        })
                    }
                    Some(Step::Check(e)) => {
                        let sc = self.config.setup[i].scales;
                        let w = match e.address() {
                            object::FORCE_SCALE => Some(sc.force_mn),
                            object::POSITION_SCALE => Some(sc.position_nm),
                            _ => e.default_for(node).map(|w| w as u32),
                        };
                        w.and_then(|w| {
                            (v != w).then_some(MasterFault::ScaleMismatch {
                                node,
                                address,
                                value: v,
                            })
                        })
                    }
                    Some(Step::Pdo(w, p)) => {
                        (self.config.setup[i].pdo(w)).and_then(|t| remap::check(t, w, p, node, v))
                    }
                    Some(st @ (Step::ErrorRegister | Step::Enable(_))) => {
                        match self.on_enable_read(i, node, st, v, now_us) {
                            enable::Outcome::Next => None,
                            enable::Outcome::Fault(f) => Some(f),
                            enable::Outcome::Retry => {
                                self.sdo_sent_us = None;
                                self.retry_at_us = Some(now_us + enable::RETRY_US);
                                return MasterEvent::None;
                            }
                        }
                    }
                    _ => None,
                };
                if let Some(f) = bad {
                    return self.bring_up_fault(f, now_us);
                }
            }
            SdoResponse::Download(_) => {}
            // Bring-up reads and writes expedited values only: a segmented
            // answer is no answer (the SDO timeout follows).
            SdoResponse::UploadInit(..)
            | SdoResponse::UploadSegment { .. }
            | SdoResponse::DownloadSegment { .. } => return MasterEvent::None,
        }
        self.sdo_sent_us = None;
        self.advance(now_us).unwrap_or(MasterEvent::None)
    }

    /// The next configuration step; after the last drive's last, NMT
    /// start to all (the phase event).
    pub(super) fn advance(&mut self, now_us: u64) -> Option<MasterEvent> {
        let (d, s) = self.step;
        let n = self.config.setup.get(d).map_or(0, |c| steps(c).len());
        self.step = if s + 1 < n { (d, s + 1) } else { (d + 1, 0) };
        if self.step.0 >= DRIVES {
            self.nmt_all(NmtCommand::Start);
            self.present = 0;
            return Some(self.set_phase(Phase::Starting, now_us));
        }
        None
    }

    /// Passes over the steps that are not needed now (the fault reset of
    /// a drive in no FAULT state); the phase event when that ended the
    /// configuration.
    pub(super) fn skip_steps(&mut self, now_us: u64) -> Option<MasterEvent> {
        while let Some(Step::Enable(e)) = self.current_step() {
            if !self.enable_skipped(self.step.0, e) {
                break;
            }
            if let Some(ev) = self.advance(now_us) {
                return Some(ev);
            }
        }
        None
    }

    /// Queues `command` for every drive: one broadcast frame, or one frame
    /// per drive ([`MasterConfig::nmt_addressed`]).
    pub(super) fn nmt_all(&mut self, command: NmtCommand) {
        if self.config.nmt_addressed {
            self.nmt_each(command);
        } else {
            let _ = self.pending.push(Nmt {
                command,
                target: None,
            });
        }
    }

    /// Queues `command` addressed to each drive.
    pub(super) fn nmt_each(&mut self, command: NmtCommand) {
        for n in self.config.drives {
            // The outbox holds 8 frames: 4 of these fit beside anything
            // else queued (at most one other NMT command).
            let _ = self.pending.push(Nmt {
                command,
                target: Some(n),
            });
        }
    }

    /// A bring-up that fails: [`Phase::Fault`] and NMT stop addressed to
    /// every drive (all of them were reset by [`Master::begin`]: each was
    /// touched), sent with the next [`Master::poll`]. A drive that was
    /// started or configured part-way stops and holds; the others ignore
    /// it (CiA 301 NMT stop is allowed from every state).
    pub(super) fn bring_up_fault(&mut self, fault: MasterFault, now_us: u64) -> MasterEvent {
        if matches!(self.phase, Phase::Fault(_)) {
            return MasterEvent::None;
        }
        self.nmt_each(NmtCommand::Stop);
        self.sdo_sent_us = None;
        self.set_phase(Phase::Fault(fault), now_us)
    }

    /// `true` while bringing the drives up.
    pub(super) fn bringing_up(&self) -> bool {
        matches!(
            self.phase,
            Phase::Booting | Phase::Configuring | Phase::Starting
        )
    }
}
