//! The scenario table (data): every fault the campaign injects, with the
//! detection bound derived from the configuration.

use super::{Bound, ControlInjection, Expect, Scenario, Side, TrajectoryChoice};
use crate::fault_inject::{Corruption, Direction, FaultAction, FaultSpec, Match, SensorFault};
use shoulder_canopen::cob_id::{CobId, NodeId, MASTER_NODE_ID};
use shoulder_canopen::emcy::{code, register, Emcy};
use shoulder_canopen::heartbeat::Heartbeat;
use shoulder_canopen::master::MasterConfig;
use shoulder_canopen::nmt::NmtState;
use shoulder_canopen::pdo::status;
use shoulder_canopen::supervision::ErrorBudget;
use shoulder_canopen::CanFrame;
use std::time::Duration;

fn frame(id: u16, d: &[u8]) -> CanFrame {
    // Only constant, valid ids and lengths are used here.
    CanFrame::standard(id, d).unwrap_or_else(|| unreachable!("valid frame"))
}

/// A drive that does not follow its setpoint: the master's force-tracking
/// rule, or a motion rule when the wrong force moves the platform faster
/// than the force window (25 ms) elapses.
const FORCE_OR_MOTION: &[&str] = &[
    "force-tracking",
    "motion-stroke",
    "motion-leg-rate",
    "motion-workspace",
    "motion-angular-rate",
    "motion-tracking-error",
    "motion-saturation",
];

/// The motion rules on measured data (the fault kinds of
/// [`shoulder_core::supervision::MotionLimit`] a disturbed motion trips):
/// [`FORCE_OR_MOTION`] without the force-tracking rule.
const MOTION_MEASURED: &[&str] = FORCE_OR_MOTION.split_at(1).1;

/// When the second sender's +-40 N pattern has spun the platform carrying
/// the default payload past the angle-rate allowance (ms from its first
/// frame, at 1 kHz's allowance, rounded up; the derivation at the scenario
/// "second-sender").
pub const SECOND_SENDER_MS: f64 = 8.7;

/// A setpoint frame with these forces (N).
fn setpoints(f: [f64; 4]) -> CanFrame {
    shoulder_canopen::pdo::RawSetpoints::saturating(&f, 1200.0)
        .map(|(sp, _)| sp)
        .and_then(|sp| sp.encode::<CanFrame>())
        .unwrap_or_else(|_| unreachable!("valid setpoints"))
}

/// Node `n` (a drive's, 1..=4, or the master's).
fn node(n: u8) -> NodeId {
    NodeId::new(n).unwrap_or_else(|| unreachable!("valid node id"))
}

/// The identifier `id` as a fault's frame filter.
fn id(id: CobId) -> Match {
    Match::Id(id.raw().into())
}

/// An EMCY of drive `n` with error code `c` (generic error register bit).
fn emcy(n: u8, c: u16) -> CanFrame {
    let e = Emcy {
        node: node(n),
        code: c,
        register: register::GENERIC,
        detail: [0; 5],
    };
    e.encode().unwrap_or_else(|_| unreachable!("valid frame"))
}

/// An Operational heartbeat of drive `n`.
fn heartbeat(n: u8) -> CanFrame {
    let h = Heartbeat {
        node: node(n),
        state: NmtState::Operational,
    };
    h.encode().unwrap_or_else(|_| unreachable!("valid frame"))
}

/// Objects the master reads back in one round (every drive's
/// `0x1006`, `0x1016:01`, `0x1017`, and `0x2000`, `0x6041` of a shoulder
/// drive).
fn readback_pairs(m: &MasterConfig) -> u64 {
    m.readback_round()
}

/// `frame` once per cycle.
fn inject(frame: CanFrame) -> FaultAction {
    FaultAction::Inject {
        frame,
        per_cycle: 1,
    }
}

/// Every scenario, with bounds derived from `m` (the master's
/// configuration) and `max_fk_failures` (the controller's).
pub fn scenarios(m: &MasterConfig, max_fk_failures: u16, at: u64) -> Vec<Scenario> {
    use Direction::{Rx, Tx};
    use Side::{Drives, Master};
    let stale = Bound::Cycles(m.stale_cycles as u64 + 1);
    let budget = ErrorBudget::new(m.error_weight, m.error_limit);
    let per_cycle = budget
        .cycles_to_fault_at_one_per_cycle()
        .unwrap_or(u16::MAX) as u64;
    let errors = Bound::Cycles(per_cycle.max(m.stale_cycles as u64) + 1);
    let fk = Bound::Cycles(max_fk_failures as u64 + 2);
    let immediate = Bound::Cycles(1);
    // A jump shows in the first cycle after it; noise of sigma 20 mm passes
    // the 4 mm check (2 m/s at 500 Hz) with probability 0.11 per cycle:
    // 5 cycles (p < 2e-5).
    let jump = Bound::Cycles(5);
    // Every other cycle missed: (limit + 1) / (weight / 2 - 1) cycles.
    let half = (m.missed_limit as f64 + 1.0) / (m.missed_weight as f64 * 0.5 - 1.0).max(1e-9);
    let missed = Bound::Cycles(half.ceil() as u64 + 2);
    let fb = |n: u8| id(CobId::Feedback(node(n)));
    vec![
        Scenario::new("baseline", "no fault", Expect::Completes),
        Scenario::new(
            "node-killed",
            "drive 3 stops sending (all its frames)",
            Expect::Fault(&["feedback-stale"], stale),
        )
        .bus(Drives, Tx, at, FaultAction::Kill { node: 3 }),
        Scenario::new(
            "feedback-dropped",
            "drive 1's feedback lost on the way to the master",
            Expect::Fault(&["feedback-stale"], stale),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Drop {
                frames: fb(1),
                every: 1,
            },
        ),
        Scenario::new(
            "feedback-sporadic-loss",
            "one feedback frame of drive 2 in 10 lost",
            Expect::Completes,
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Drop {
                frames: fb(2),
                every: 10,
            },
        ),
        Scenario::new(
            "feedback-delayed",
            "drive 4's feedback 1.5 periods late (stale counter echo)",
            Expect::Fault(&["feedback-stale", "missed-cycles"], stale),
        ),
        Scenario::new(
            "feedback-duplicated",
            "every feedback frame of drive 2 twice",
            Expect::Fault(&["protocol-errors"], errors),
        )
        .bus(Master, Rx, at, FaultAction::Duplicate { frames: fb(2) }),
        Scenario::new(
            "feedback-reordered",
            "drive 1's feedback frames swapped in pairs (every other cycle late)",
            Expect::Fault(&["missed-cycles"], missed),
        )
        .bus(Master, Rx, at, FaultAction::Reorder { frames: fb(1) }),
        Scenario::new(
            "feedback-truncated",
            "drive 4's feedback one byte short (wrong length)",
            Expect::Fault(&["protocol-errors", "feedback-stale"], errors),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(4),
                how: Corruption::Truncate,
            },
        ),
        Scenario::new(
            "feedback-out-of-range",
            "drive 4's force field 0x7FFF (beyond +-20000)",
            Expect::Fault(&["protocol-errors", "feedback-stale"], errors),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(4),
                how: Corruption::OutOfRange(4),
            },
        ),
        Scenario::new(
            "feedback-bit-flips",
            "one random bit flipped in each of drive 2's feedback frames",
            Expect::Either,
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(2),
                how: Corruption::FlipBits(1),
            },
        ),
        Scenario::new(
            "unknown-ids",
            "a frame with unknown id 0x123 every cycle",
            Expect::Fault(&["protocol-errors"], errors),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Inject {
                frame: frame(0x123, &[0xAA; 8]),
                per_cycle: 1,
            },
        ),
        Scenario::new(
            "flood",
            "drive 2 babbles: its heartbeat 40 times per cycle",
            Expect::Fault(&["bus-flood"], Bound::Cycles(m.flood_cycles as u64 + 1)),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Inject {
                frame: heartbeat(2),
                per_cycle: 40,
            },
        ),
        Scenario::new(
            "emcy-fault",
            "EMCY 0x5000 (hardware) from drive 2, once",
            Expect::Fault(&["emcy"], immediate),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Inject {
                frame: emcy(2, code::HARDWARE),
                per_cycle: 1,
            },
        ),
        Scenario::new(
            "emcy-warning-once",
            "EMCY 0xFF01 (force limited) from drive 1, once",
            Expect::Completes,
        ),
        Scenario::new(
            "emcy-warning-stream",
            "EMCY 0xFF01 from drive 1 every cycle",
            Expect::Fault(&["protocol-errors"], errors),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Inject {
                frame: emcy(1, code::FORCE_LIMIT),
                per_cycle: 1,
            },
        ),
        Scenario::new(
            "master-heartbeat-lost",
            "the master's heartbeat no longer reaches the drives",
            Expect::Fault(
                &["emcy", "drive-left-operational"],
                Bound::Millis(m.drive_master_timeout_ms as f64, 2),
            ),
        )
        .bus(
            Master,
            Tx,
            at,
            FaultAction::Drop {
                frames: id(CobId::Heartbeat(MASTER_NODE_ID)),
                every: 1,
            },
        ),
        Scenario::new(
            "drive-heartbeat-lost",
            "drive 3's heartbeat lost (its feedback still arrives)",
            Expect::Fault(
                &["heartbeat-lost"],
                Bound::Millis(m.drive_timeout_ms as f64, 2),
            ),
        )
        .bus(
            Drives,
            Tx,
            at,
            FaultAction::Drop {
                frames: id(CobId::Heartbeat(node(3))),
                every: 1,
            },
        ),
        Scenario::new(
            "error-passive",
            "the master's CAN controller reports error passive",
            Expect::Fault(&["bus-state"], immediate),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Condition {
                condition: shoulder_bus::BusCondition::Passive,
            },
        ),
        Scenario::new(
            "bus-off",
            "the master's CAN controller goes bus-off",
            Expect::BusOff(immediate),
        )
        .bus(Master, Tx, at, FaultAction::BusOff),
        Scenario::new(
            "normal-bus",
            "a fifth node (heartbeat, EMCY, TPDO2) read by a service tool (SDO), LSS, a tool reading drive 2",
            Expect::Completes,
        )
        .bus(Drives, Tx, at, inject(frame(0x705, &[0x05])))
        .bus(Drives, Tx, at, inject(frame(0x605, &[0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0])))
        .bus(
            Drives,
            Tx,
            at,
            inject(frame(0x585, &[0x43, 0x18, 0x10, 0x01, 0x78, 0x56, 0x34, 0x12])),
        )
        .bus(Drives, Tx, at, inject(frame(0x085, &[0x00, 0x50, 0x01, 0, 0, 0, 0, 0])))
        .bus(Drives, Tx, at, inject(frame(0x285, &[1, 2, 3, 4])))
        .bus(Drives, Tx, at, inject(frame(0x7E5, &[0x5E, 0, 0, 0, 0, 0, 0, 0])))
        .bus(Drives, Tx, at, inject(frame(0x602, &[0x40, 0x18, 0x10, 0x01, 0, 0, 0, 0]))),
        Scenario::new(
            "tool-sdo-write",
            "a service tool writes drive 3's master-heartbeat consumer 0x1016:01",
            Expect::Fault(&["foreign-sdo-write"], immediate),
        )
        .bus(
            Drives,
            Tx,
            at,
            inject(frame(0x603, &[0x23, 0x16, 0x10, 0x01, 0xF4, 0x01, 0x7F, 0x00])),
        ),
        Scenario::new(
            "drive-reports-fault",
            "drive 2's feedback reports FAULT (its EMCY lost)",
            Expect::Fault(&["drive-status"], immediate),
        )
        .bus(
            Master,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: fb(2),
                how: Corruption::Status(status::ENABLED | status::FAULT),
            },
        ),
        Scenario::new(
            "drive-ignores-setpoints",
            "drive 3 applies 100 N whatever the master sends (its setpoint replaced on the way)",
            Expect::Fault(
                FORCE_OR_MOTION,
                Bound::Millis(m.force_error_ms as f64, 2),
            ),
        )
        .bus(
            Drives,
            Rx,
            at,
            FaultAction::Corrupt {
                frames: id(CobId::Setpoints),
                how: Corruption::Set16 {
                    offset: 4,
                    value: 1000,
                },
            },
        ),
        {
            // The write reaches drive 3 but not the master (a tool behind
            // a gateway): only the read-back can find it, within one round
            // of every drive's objects.
            let round = readback_pairs(m) * m.readback_every as u64;
            let mut s = Scenario::new(
                "watchdog-zeroed-unseen",
                "a tool the master cannot hear writes drive 3's SYNC watchdog 0x1006 to 0",
                Expect::Fault(&["readback-mismatch"], Bound::Cycles(round + 2)),
            );
            s.bus.push((
                Drives,
                FaultSpec {
                    direction: Rx,
                    start: at,
                    end: Some(at + 1),
                    action: inject(frame(0x603, &[0x23, 0x06, 0x10, 0x00, 0, 0, 0, 0])),
                },
            ));
            // At 50..2000 Hz the round (and 100 cycles before it) fits.
            s.min_duration = Some(2.0);
            s
        },
        sensor(
            "sensor-nan",
            "leg 2's LVDT reads NaN",
            SensorFault::Nan { leg: 1 },
            Expect::Fault(&["emcy"], immediate),
        ),
        sensor(
            "sensor-out-of-range",
            "leg 1's LVDT reads 2.0 m",
            SensorFault::OutOfRange { leg: 0, value: 2.0 },
            Expect::Fault(&["sensor-jump", "fk"], fk),
        ),
        sensor(
            "sensor-inconsistent",
            "leg 3's LVDT reads 5 mm long",
            SensorFault::Offset {
                leg: 2,
                offset: 5e-3,
            },
            Expect::Fault(&["sensor-jump", "fk"], fk),
        ),
        sensor(
            "sensor-stuck",
            "leg 4's LVDT frozen",
            SensorFault::Stuck { leg: 3 },
            Expect::Either,
        ),
        {
            let mut s = sensor(
                "sensor-noise-burst",
                "20 mm noise on leg 1 for 20 cycles",
                SensorFault::Noise {
                    leg: 0,
                    sigma: 20e-3,
                },
                Expect::Fault(&["sensor-jump", "fk"], jump),
            );
            s.sensor = s.sensor.map(|(f, _)| (f, Some(at + 20)));
            s
        },
        {
            let mut s = Scenario::new(
                "control-nan",
                "the controller outputs NaN for drive 2",
                Expect::Fault(&["non-finite-setpoint"], immediate),
            );
            s.control = Some(ControlInjection::Nan);
            s
        },
        {
            let mut s = Scenario::new(
                "saturation",
                "controller fault: 1500 N internal force (null space), all legs at the limit",
                // A saturated platform of 1 kg accelerates hard: the legs'
                // speed limit (sensor-jump) or the motion supervision's rate
                // limits may trip first.
                Expect::Fault(
                    &[
                        "saturation",
                        "sensor-jump",
                        "motion-angular-rate",
                        "motion-leg-rate",
                    ],
                    Bound::Cycles(m.saturation_cycles as u64 + 1),
                ),
            );
            s.control = Some(ControlInjection::Preload(1500.0));
            s
        },
        {
            let mut s = Scenario::new(
                "trajectory-outside",
                "a via point at 0.7 rad (workspace +-pi/6)",
                Expect::Rejected,
            );
            s.trajectory = TrajectoryChoice::Outside;
            s
        },
        {
            let mut s = Scenario::new(
                "gains-zero",
                "[control] kp = kv = 0 in the parameter file (open loop, 3 s, bare platform)",
                Expect::FaultUnbounded(&["motion-tracking-error", "motion-workspace"]),
            );
            // On the bare platform (`[payload] mass = 0.0`). Without gains
            // computed torque still cancels gravity at the measured pose
            // (`G(theta_hat)`), so the open loop is a double integrator
            // driven by the noise and the drive lag, not the top-heavy
            // platform falling: its drift is the noise torque over the
            // inertia. The light arm (16x the inertia about the tilt axes)
            // slows it so much that on the sample trajectory it stays
            // inside the 0.05 rad tracking limit (measured: 4.3e-2 rad at most over 8.5 s,
            // `host --params g0.toml --iface virtual run --lockstep`), so
            // there is nothing unsafe to catch; the bare platform drifts
            // out within 3 s, which is what the row checks.
            s.params = Some(|p| {
                p.control.kp = [0.0; 3];
                p.control.kv = [0.0; 3];
                p.payload = shoulder_params::PayloadSection::NONE;
            });
            s.duration = Some(3.0);
            s
        },
        {
            let mut s = Scenario::new(
                "trajectory-too-fast",
                "0.4 rad on every axis in 40 ms (inside the workspace, far beyond the rate limits)",
                // The spline's acceleration is beyond the limit from its
                // second sample (t = 1 period) on.
                Expect::Fault(
                    &["motion-desired-rate", "motion-desired-acceleration"],
                    Bound::Cycles(2),
                ),
            );
            s.trajectory = TrajectoryChoice::TooFast;
            s
        },
        Scenario::new(
            "second-sender",
            "another sender's setpoints (+-40 N) after each of ours, unheard by the master",
            // The first foreign frame follows our setpoints of cycle
            // `at` + 1; its force builds up through the drives' 3 ms lag
            // (`[plant] force_lag`, tau): F(t) = 40 N (1 - e^(-t/tau)). The
            // pattern (+, -, +, -) turns the platform about z1, its light
            // direction: torque T = 2.79 N m at home, spin inertia 6.7e-3
            // kg m^2 with the default light arm (its axial 0.0044 on the
            // bare machine's 2.3e-3), a = T/I = 413 rad/s^2 (bare: 1190;
            // the Python model of can/python_drives.py gives 414 and 1193),
            // so omega(t) = a (t - tau (1 - e^(-t/tau))) reaches the rate
            // allowance (`max_angular_rate` 2 rad/s + 2 `angle_resolution`
            // 2e-4 rad per sample: 2.2 rad/s at 500 Hz, 2.4 at 1 kHz) at
            // t = 8.13 ms and 8.65 ms (bare: 4.0 and 4.3 ms); the bound takes
            // the later (rounded up to 0.1 ms), and one cycle for the sample
            // that shows it (a rate measured over a period lags the
            // instant by half of one): 8.7 ms + 1 cycle (6 cycles at
            // 500 Hz, 10 at 1 kHz; measured 5 and 10).
            // `tests/tests/campaign.rs` recomputes the 8.65 ms from the
            // model.
            Expect::Fault(MOTION_MEASURED, Bound::Millis(SECOND_SENDER_MS, 1)),
        )
        .bus(
            Master,
            Tx,
            at,
            FaultAction::After {
                frames: Match::Id(u32::from(shoulder_canopen::cob_id::RPDO_SETPOINTS)),
                frame: setpoints([40.0, -40.0, 40.0, -40.0]),
            },
        ),
    ]
    .into_iter()
    .map(|s| finish(s, at))
    .collect()
}

/// The scenarios whose faults need the injection cycle in a frame.
fn finish(mut s: Scenario, at: u64) -> Scenario {
    match s.name {
        "feedback-delayed" => {
            s.bus.push((
                Side::Master,
                FaultSpec {
                    direction: Direction::Rx,
                    start: at,
                    end: None,
                    // Replaced by the period-dependent delay in `run_one`.
                    action: FaultAction::Delay {
                        frames: id(CobId::Feedback(node(4))),
                        by: Duration::ZERO,
                    },
                },
            ));
        }
        "emcy-warning-once" => {
            s.bus.push((
                Side::Drives,
                FaultSpec {
                    direction: Direction::Tx,
                    start: at,
                    end: Some(at + 1),
                    action: FaultAction::Inject {
                        frame: emcy(1, code::FORCE_LIMIT),
                        per_cycle: 1,
                    },
                },
            ));
        }
        _ => {}
    }
    s
}

fn sensor(name: &'static str, what: &'static str, f: SensorFault, e: Expect) -> Scenario {
    let mut s = Scenario::new(name, what, e);
    s.sensor = Some((f, None));
    s
}
