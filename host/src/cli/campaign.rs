//! `host campaign`: the fault campaign of `shoulder_sim::campaign` (every
//! fault scenario against the simulated shoulder on the in-process bus) and
//! its table: scenario, injected at cycle, detected at cycle, latency,
//! reaction, max force, max tracking error, NaN commands, limit violations,
//! pass/fail (`--json`: one object per scenario). Exits non-zero if any
//! scenario fails.

use super::write_out;
use crate::error::{HostError, Result};
use clap::Args;
use serde_json::json;
use shoulder_params::Params;
use shoulder_sim::campaign::{loop_config, run_one, scenarios, CampaignSettings, Scenario};
use std::io::Write;

/// `campaign` options.
#[derive(Debug, Clone, Args)]
pub struct CampaignArgs {
    /// Control rate (Hz).
    #[arg(long, default_value_t = 500.0)]
    pub rate: f64,
    /// Length of each scenario's run (s).
    #[arg(long, default_value_t = 0.8)]
    pub duration: f64,
    /// The cycle at which the faults start.
    #[arg(long, default_value_t = 100)]
    pub inject_at: u64,
    /// Run only the scenarios whose name contains this text.
    #[arg(long)]
    pub only: Option<String>,
    /// Seed of the random choices (bit flips, noise).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// List the scenarios and their bounds, run nothing.
    #[arg(long)]
    pub list: bool,
    /// Run each scenario in real time (master and drives in two threads on
    /// the wall clock) instead of lockstep; a loaded machine may then starve
    /// the simulation into a false alarm.
    #[arg(long)]
    pub realtime: bool,
}

impl CampaignArgs {
    /// The engine's settings.
    pub fn settings(&self) -> CampaignSettings {
        CampaignSettings {
            rate: self.rate,
            duration: self.duration,
            inject_at: self.inject_at,
            seed: self.seed,
            realtime: self.realtime,
        }
    }
}

fn opt(v: Option<u64>) -> String {
    v.map_or("-".into(), |v| v.to_string())
}

/// `campaign`.
pub fn run(params: &Params, args: &CampaignArgs, json: bool, out: &mut dyn Write) -> Result<()> {
    if !(args.rate.is_finite() && (50.0..=2000.0).contains(&args.rate)) {
        return Err(HostError::arg("--rate", "must be 50..=2000 Hz"));
    }
    if !(args.duration.is_finite() && (0.1..=60.0).contains(&args.duration)) {
        return Err(HostError::arg("--duration", "must be 0.1..=60 s"));
    }
    let total = (args.duration * args.rate) as u64;
    params
        .check_control_rate(args.rate)
        .map_err(|m| HostError::arg("--rate", m))?;
    if args.inject_at < 10 || args.inject_at.saturating_add(10) > total {
        return Err(HostError::arg(
            "--inject-at",
            "must leave 10 cycles before and after it within --duration",
        ));
    }
    let config = loop_config(args.rate);
    let max_fk = params.controller_params::<f64>().max_fk_failures;
    let all = scenarios(&config.master, max_fk, args.inject_at);
    let chosen: Vec<&Scenario> = all
        .iter()
        .filter(|s| args.only.as_deref().is_none_or(|o| s.name.contains(o)))
        .collect();
    if chosen.is_empty() {
        return Err(HostError::arg("--only", "matches no scenario (see --list)"));
    }
    if args.list {
        let mut t = String::new();
        for s in &chosen {
            t += &format!(
                "{:<24} bound {:>4}  {}\n",
                s.name,
                opt(s.bound(args.rate)),
                s.what
            );
        }
        return write_out(out, &t);
    }
    let mut rows = Vec::new();
    for s in chosen {
        rows.push(run_one(s, params, &args.settings(), &config)?);
    }
    let failed = rows.iter().filter(|r| !r.pass()).count();
    if json {
        let v: Vec<_> = rows
            .iter()
            .map(|r| {
                json!({
                    "scenario": r.name, "injected": r.what, "injected_at_cycle": r.injected,
                    "detected": r.kind, "detected_at_cycle": r.detected, "latency_cycles": r.latency(),
                    "bound_cycles": r.bound, "safe_state_cycle": r.safe_state, "reaction": r.reaction,
                    "max_force_n": r.max_force, "max_tracking_error_rad": r.max_error,
                    "max_true_angle_rad": r.max_angle, "nan_commands_on_bus": r.nan_sent,
                    "nan_commands_refused": r.nan_refused, "limit_violations": r.limit_violations,
                    "cycles": r.cycles, "missed_cycles": r.missed, "sync_losses": r.sync_losses,
                    "pass": r.pass(),
                    "failures": r.failures,
                })
            })
            .collect();
        let doc = json!({"rate_hz": args.rate, "duration_s": args.duration,
            "inject_at_cycle": args.inject_at, "scenarios": v, "failed": failed});
        write_out(out, &(doc.to_string() + "\n"))?;
    } else {
        let mut t = format!(
            "{:<24} {:>4} {:>5} {:>4} {:>5} {:<27} {:<10} {:>5} {:>7} {:>7} {:>7} {:>4} {:>4}  {}\n",
            "scenario",
            "inj",
            "det",
            "lat",
            "bound",
            "detected as",
            "reaction",
            "safe",
            "maxF N",
            "err rad",
            "ang rad",
            "NaN",
            "lim",
            "result"
        );
        for r in &rows {
            t += &format!(
                "{:<24} {:>4} {:>5} {:>4} {:>5} {:<27} {:<10} {:>5} {:>7.1} {:>7.4} {:>7.4} {:>4} {:>4}  {}\n",
                r.name,
                r.injected,
                opt(r.detected),
                opt(r.latency()),
                opt(r.bound),
                r.kind.unwrap_or("-"),
                r.short_reaction(),
                opt(r.safe_state),
                r.max_force,
                r.max_error,
                r.max_angle,
                r.nan_sent,
                r.limit_violations,
                if r.pass() {
                    "pass".to_string()
                } else {
                    format!("FAIL: {}", r.failures.join("; "))
                }
            );
        }
        t += &format!(
            "{} scenarios at {} Hz, {} s each, faults from cycle {}: {} passed, {} failed; \
             ang: largest true angle, limit {:.4} rad (workspace + [supervision] stop_margin)\n",
            rows.len(),
            args.rate,
            args.duration,
            args.inject_at,
            rows.len() - failed,
            failed,
            params.geometry.workspace_limit + params.supervision.stop_margin
        );
        write_out(out, &t)?;
    }
    if failed > 0 {
        return Err(HostError::Check(format!("{failed} scenario(s) failed")));
    }
    Ok(())
}
