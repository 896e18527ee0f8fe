//! The controller node on a CAN bus, in real time: the core's
//! [`Master`] (bring-up, SYNC, setpoints, shutdown) around a
//! [`CycleController`] (FK + control law), over any [`Transport`].
//!
//! One cycle: wait for the cycle's start, send SYNC, collect the four
//! feedback TPDOs (up to [`LoopConfig::feedback_deadline`] of the period),
//! run the controller, send the setpoint RPDO. A cycle whose feedback is
//! incomplete at the deadline reuses nothing: the controller is not run and
//! no setpoint is sent, so the drives' setpoint timeout (3 SYNCs) makes
//! them hold if it persists; it is counted as a missed cycle. The master
//! stops (NMT stop, the drives hold) at the end of the run, on any
//! [`MasterFault`], on a controller error and on a bus error.

use crate::can::{BusCondition, Received, Transport};
use crate::error::{HostError, Result};
use crate::rt::SimClock;
use shoulder_core::protocol::master::{Master, MasterConfig, MasterFault, Phase};
use shoulder_core::protocol::CanFrame;
use std::time::{Duration, Instant};

/// What the control loop computes each cycle.
pub trait CycleController {
    /// How long the run lasts (s, from the first cycle).
    fn duration(&self) -> f64;
    /// One cycle at time `t` (s since the first cycle's nominal start; the
    /// time the SYNC went out, so it jitters) from the measured leg
    /// lengths (m) and forces (N): the force setpoints (N). An error stops
    /// the run safely.
    fn update(
        &mut self,
        t: f64,
        lengths: &[f64; 4],
        forces: &[f64; 4],
    ) -> std::result::Result<[f64; 4], String>;
}

/// Loop timing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopConfig {
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// Fraction of the period to wait for the feedback.
    pub feedback_deadline: f64,
    /// Master (bring-up) configuration.
    pub master: MasterConfig,
    /// Time allowed for bring-up (s).
    pub bring_up_timeout: f64,
    /// Simulated time per wall time (0 < S <= 1, `--time-scale`): the
    /// SYNC period in wall time is `1 / rate_hz / S`, every time given to
    /// the master (heartbeats, timeouts, SDO, bring-up, stop deadline) and
    /// to the controller is simulated time ([`SimClock`]); the controller's
    /// dt stays `1 / rate_hz`. The drives must run at the same scale.
    pub time_scale: f64,
}

impl Default for LoopConfig {
    fn default() -> Self {
        LoopConfig {
            rate_hz: 1000.0,
            feedback_deadline: 0.8,
            master: MasterConfig::default(),
            bring_up_timeout: 5.0,
            time_scale: 1.0,
        }
    }
}

/// What happened in a run.
#[derive(Debug, Clone, Default)]
pub struct LoopReport {
    /// Bring-up time (s, simulated).
    pub bring_up_s: f64,
    /// Cycles run (SYNCs sent).
    pub cycles: u64,
    /// Cycles whose feedback was incomplete at the deadline.
    pub missed_cycles: u64,
    /// Feedback frames that arrived after their cycle.
    pub late_feedback: u64,
    /// Frames for the master that did not decode.
    pub malformed: u64,
    /// Cycles whose SYNC went out more than half a period late.
    pub late_syncs: u64,
    /// SYNC-sent to setpoint-sent times (µs, wall time), one per completed cycle.
    pub latency_us: Vec<u32>,
    /// How late each SYNC went out after its due time (µs, wall time), one per cycle.
    pub sync_late_us: Vec<u32>,
    /// Largest setpoint magnitude sent (N).
    pub max_force: f64,
    /// Setpoints saturated at the force limit.
    pub saturated: u64,
    /// Why the run ended early, if it did.
    pub stopped_early: Option<String>,
    /// The drives did not all confirm the stop.
    pub stop_timed_out: bool,
    /// Bus conditions reported by error frames.
    pub bus_errors: Vec<BusCondition>,
}

impl LoopReport {
    /// The `p`-quantile (0..=1) of the latency (µs).
    pub fn latency_quantile(&self, p: f64) -> Option<u32> {
        if self.latency_us.is_empty() {
            return None;
        }
        let mut v = self.latency_us.clone();
        v.sort_unstable();
        let i = ((v.len() - 1) as f64 * p.clamp(0.0, 1.0)).round() as usize;
        v.get(i).copied()
    }
}

fn fault_text(f: &MasterFault) -> String {
    match f {
        MasterFault::BootTimeout { missing } => {
            format!("no boot-up from drives (mask 0b{missing:04b})")
        }
        MasterFault::SdoAbort {
            node,
            address,
            code,
        } => format!(
            "drive {} aborted SDO 0x{:04X}:{:02X} with 0x{code:08X} ({})",
            node.get(),
            address.index,
            address.sub,
            shoulder_core::protocol::sdo::abort::describe(*code)
        ),
        MasterFault::SdoTimeout { node, address } => format!(
            "drive {} did not answer SDO 0x{:04X}:{:02X}",
            node.get(),
            address.index,
            address.sub
        ),
        MasterFault::ScaleMismatch {
            node,
            address,
            value,
        } => format!(
            "drive {} uses another PDO scale (0x{:04X}:{:02X} = {value})",
            node.get(),
            address.index,
            address.sub
        ),
        MasterFault::StateTimeout { missing } => {
            format!("drives did not reach the state in time (mask 0b{missing:04b})")
        }
        MasterFault::HeartbeatLost { node } => format!("heartbeat of drive {} lost", node.get()),
        MasterFault::DriveLeftOperational { node, state } => {
            format!("drive {} left operational ({})", node.get(), state.name())
        }
        MasterFault::Emcy { node, code } => format!("EMCY 0x{code:04X} from drive {}", node.get()),
    }
}

struct Io<'a> {
    bus: &'a mut dyn Transport,
    master: Master,
    clock: SimClock,
    report: LoopReport,
}

impl Io<'_> {
    fn now_us(&self) -> u64 {
        self.clock.now_us()
    }

    fn send(&mut self, f: &CanFrame) -> Result<()> {
        self.bus.send(f)?;
        Ok(())
    }

    fn poll(&mut self) -> Result<()> {
        let now = self.now_us();
        let (out, _) = self.master.poll::<CanFrame>(now);
        for f in &out {
            self.send(f)?;
        }
        Ok(())
    }

    /// Receives for up to `wait`; feeds the master.
    fn pump(&mut self, wait: Duration) -> Result<bool> {
        match self.bus.recv(wait)? {
            Some(Received::Frame(f)) => {
                let now = self.now_us();
                self.master.on_frame(&f.frame, now);
                Ok(true)
            }
            Some(Received::Error(_, c)) => {
                self.report.bus_errors.push(c);
                if c == BusCondition::BusOff {
                    return Err(HostError::Other(format!("{} is bus-off", self.bus.name())));
                }
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn fault(&self) -> Option<String> {
        match self.master.phase() {
            Phase::Fault(f) => Some(fault_text(&f)),
            _ => None,
        }
    }
}

/// Brings the drives up, runs `controller` at `config.rate_hz`, stops the
/// drives. Bring-up failures are errors; faults during the run end it early
/// (reported in [`LoopReport::stopped_early`]) after a safe stop.
pub fn run_loop(
    bus: &mut dyn Transport,
    controller: &mut dyn CycleController,
    config: &LoopConfig,
) -> Result<LoopReport> {
    if !(config.rate_hz.is_finite() && config.rate_hz > 0.0 && config.rate_hz <= 2000.0) {
        return Err(HostError::arg("--rate", "must be a number in (0, 2000] Hz"));
    }
    let mut io = Io {
        bus,
        master: Master::new(config.master),
        clock: SimClock::start(config.time_scale).map_err(|e| HostError::arg("--time-scale", e))?,
        report: LoopReport::default(),
    };
    // Bring-up.
    let now = io.now_us();
    io.master.begin(now);
    let deadline = io
        .clock
        .instant_of(io.clock.now_s() + config.bring_up_timeout);
    loop {
        io.poll()?;
        if let Some(f) = io.fault() {
            return Err(HostError::Other(format!("bring-up failed: {f}")));
        }
        if io.master.phase() == Phase::Operational {
            break;
        }
        if Instant::now() > deadline {
            return Err(HostError::Other("bring-up timed out".into()));
        }
        while io.pump(Duration::from_micros(500))? {}
    }
    io.report.bring_up_s = io.clock.now_s();
    log::info!("bring-up done in {:.3} s", io.report.bring_up_s);

    let result = cycles(&mut io, controller, config);
    // Safe stop, whatever happened.
    let now = io.now_us();
    io.master.shutdown(now);
    let stop_deadline = io.clock.instant_of(io.clock.now_s() + 2.0);
    while !matches!(io.master.phase(), Phase::Stopped) && Instant::now() < stop_deadline {
        io.poll()?;
        while io.pump(Duration::from_micros(500))? {}
    }
    io.report.stop_timed_out = io.master.phase() != Phase::Stopped || io.master.stop_timed_out();
    let s = io.master.stats();
    io.report.late_feedback = s.late_feedback;
    io.report.malformed = s.malformed;
    if let Err(e) = result {
        io.report.stopped_early = Some(e.to_string());
    }
    Ok(io.report)
}

fn cycles(
    io: &mut Io<'_>,
    controller: &mut dyn CycleController,
    config: &LoopConfig,
) -> Result<()> {
    // Wall time from here on; simulated time only through `io.clock`.
    let period = io.clock.wall(1.0 / config.rate_hz);
    let deadline = period.mul_f64(config.feedback_deadline.clamp(0.1, 0.95));
    let n = (controller.duration() * config.rate_hz).ceil().max(0.0) as u64;
    let start = Instant::now() + period;
    for k in 0..n {
        let due = start + period * k as u32;
        // Wait for the cycle, receiving meanwhile. No busy wait: the SYNC
        // jitters by the timer slack (tens of µs), and the drives sample at
        // the SYNC they receive, so the controller sees the true time.
        while let Some(left) = due.checked_duration_since(Instant::now()) {
            io.pump(left)?;
        }
        io.poll()?;
        if let Some(f) = io.fault() {
            return Err(HostError::Other(f));
        }
        if Instant::now().duration_since(due) > period / 2 {
            io.report.late_syncs += 1;
        }
        let Some(sync) = io.master.sync::<CanFrame>() else {
            return Err(HostError::Other("master left operational".into()));
        };
        let t_sync = Instant::now();
        io.send(&sync)?;
        io.report.sync_late_us.push(
            t_sync
                .saturating_duration_since(due)
                .as_micros()
                .min(u32::MAX as u128) as u32,
        );
        io.report.cycles += 1;
        while !io.master.cycle_complete() {
            let el = t_sync.elapsed();
            if el >= deadline {
                break;
            }
            io.pump(deadline - el)?;
        }
        if !io.master.cycle_complete() {
            io.report.missed_cycles += 1;
            continue;
        }
        let mut lengths = [0.0; 4];
        let mut forces = [0.0; 4];
        for (i, fb) in io.master.feedback().iter().enumerate() {
            if let Some(fb) = fb {
                lengths[i] = fb.position::<f64>();
                forces[i] = fb.force::<f64>();
            }
        }
        // The drives sampled at the SYNC: evaluate the controller there.
        let t = io.clock.at(t_sync) - io.clock.at(start);
        let sp = controller
            .update(t, &lengths, &forces)
            .map_err(HostError::Other)?;
        let (frame, saturated) = io
            .master
            .setpoints::<CanFrame, f64>(&sp)
            .map_err(|e| HostError::Other(format!("setpoints not sent: {e}")))?;
        io.send(&frame)?;
        io.report
            .latency_us
            .push(t_sync.elapsed().as_micros().min(u32::MAX as u128) as u32);
        io.report.saturated += saturated as u64;
        let lim = io.master.force_limit::<f64>();
        io.report.max_force = sp
            .iter()
            .fold(io.report.max_force, |m, f| m.max(f.abs().min(lim)));
    }
    Ok(())
}
