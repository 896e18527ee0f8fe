//! Judging a run: the checks every scenario must pass, and the ones its
//! expectation adds.

use super::{Expect, Outcome, Scenario};
use shoulder_bus::master_loop::LoopReport;
use shoulder_canopen::supervision::SAFE_STOP_CYCLES;

pub(super) fn judge(s: &Scenario, report: &LoopReport, o: &mut Outcome) {
    if o.nan_sent > 0 {
        o.failures
            .push(format!("{} malformed setpoint frames", o.nan_sent));
    }
    if o.limit_violations > 0 {
        o.failures
            .push(format!("{} forces beyond the limit", o.limit_violations));
    }
    if !(o.max_angle <= o.stop_limit) {
        o.failures.push(format!(
            "the platform reached {:.4} rad, beyond the workspace plus the margin ({:.4} rad)",
            o.max_angle, o.stop_limit
        ));
    }
    if let Some(d) = o.detected {
        if d < o.injected {
            o.failures.push(format!(
                "fault before the injection (cycle {d}): false alarm"
            ));
        }
    }
    let safe_within = |o: &mut Outcome| match (o.detected, o.safe_state) {
        (Some(d), Some(s)) if s.saturating_sub(d) <= SAFE_STOP_CYCLES as u64 + 1 => {}
        (Some(d), Some(s)) => o
            .failures
            .push(format!("safe state {} cycles after detection", s - d)),
        _ => o.failures.push("safe state not reached".into()),
    };
    match &s.expect {
        Expect::Completes => {
            if let Some(k) = o.kind {
                o.failures.push(format!("unexpected fault {k}"));
            } else if report.stopped_early.is_some() {
                o.failures.push("stopped early".into());
            }
        }
        Expect::Fault(..) | Expect::BusOff(_) => {
            let kinds: &[&str] = match &s.expect {
                Expect::Fault(k, _) => k,
                _ => &["bus-state"],
            };
            match o.kind {
                None => o.failures.push("not detected".into()),
                Some(k) if !kinds.contains(&k) => o
                    .failures
                    .push(format!("detected as {k}, expected {kinds:?}")),
                Some(_) => {}
            }
            if let (Some(l), Some(b)) = (o.latency(), o.bound) {
                if l > b {
                    o.failures.push(format!("latency {l} > bound {b}"));
                }
            }
            if matches!(s.expect, Expect::BusOff(_)) {
                if !o.drives_self_held {
                    o.failures
                        .push("the drives did not all report the lost master".into());
                }
                if o.sync_losses < 4 {
                    o.failures.push(format!(
                        "the drives' SYNC watchdog dropped {} setpoints, not all four",
                        o.sync_losses
                    ));
                }
            } else {
                safe_within(o);
            }
        }
        Expect::Either => {
            if o.kind.is_some() {
                safe_within(o);
            } else if report.stopped_early.is_some() {
                o.failures.push("stopped early without a fault".into());
            }
        }
        Expect::FaultUnbounded(kinds) => {
            match o.kind {
                None => o.failures.push("not detected".into()),
                Some(k) if !kinds.contains(&k) => o
                    .failures
                    .push(format!("detected as {k}, expected {kinds:?}")),
                Some(_) => {}
            }
            safe_within(o);
        }
        Expect::Rejected => {}
    }
}
