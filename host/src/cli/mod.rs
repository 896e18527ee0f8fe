//! The `host` command line. Each command group has its own module; this one
//! only holds the top-level parser and the dispatch.

pub mod args;
pub mod bringup;
pub mod campaign;
pub mod can;
pub mod can_shoulder;
pub mod eds;
pub mod fk;
pub mod fk_table;
pub mod kin;
pub mod kin_batch;
pub mod robust;
pub mod sync_timing;
pub mod tools;
pub mod traj;

use crate::error::Result;
use clap::{Parser, Subcommand};
use shoulder_params::Params;
use std::path::PathBuf;

/// Host tools of the Hydraulic Shoulder.
#[derive(Debug, Parser)]
#[command(name = "host", version, about, propagate_version = true)]
pub struct Cli {
    /// Parameter file (TOML); `host params` prints the defaults.
    #[arg(long, global = true, value_name = "FILE")]
    pub params: Option<PathBuf>,
    /// Machine-readable JSON output instead of text.
    #[arg(long, global = true)]
    pub json: bool,
    /// CAN interface: a SocketCAN interface (vcan0, can0) or `virtual`
    /// (the in-process bus; `run` then starts the simulated shoulder on it).
    #[arg(long, global = true, value_name = "IFACE", default_value = "vcan0")]
    pub iface: String,
    /// The command.
    #[command(subcommand)]
    pub command: Command,
}

/// Top-level commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Kinematics: inverse, forward, Jacobian.
    #[command(subcommand)]
    Kin(kin::KinCommand),
    /// Learned forward kinematics: train, evaluate, sweep, export.
    #[command(subcommand)]
    Fk(fk::FkCommand),
    /// Print the default parameter file (or the one given with --params).
    Params,
    /// CAN: live traffic decoded, per-node rates, bus load.
    Monitor(can::MonitorArgs),
    /// CAN: record traffic as a candump -L log.
    Dump(can::DumpArgs),
    /// CAN: the controller node's SYNC period, jitter and SYNC-to-setpoint
    /// latency from the receive timestamps (docs/hil.md).
    SyncTiming(sync_timing::SyncTimingArgs),
    /// CAN: send a candump -L log with its original timing.
    Replay(can::ReplayArgs),
    /// CAN: send one frame (cansend syntax, 123#DEADBEEF).
    Send(can::SendArgs),
    /// CAN: the nodes present (SDO probe of 0x1000 on every node, then identity and strings).
    Scan(tools::ScanArgs),
    /// CAN: read or write an object of any node by SDO (expedited or segmented).
    #[command(subcommand)]
    Sdo(tools::SdoCommand),
    /// CAN: send an NMT command (start, stop, preop, reset, reset-comm) to one node or all.
    Nmt(tools::NmtArgs),
    /// Decode a candump -L log offline and check it (no interface needed).
    Decode(can::DecodeArgs),
    /// The computed worst-case CAN bus load of the layout.
    Busload(can::BusloadArgs),
    /// The drives' electronic data sheet (CiA 306 EDS) from the object dictionary.
    Eds,
    /// CAN: the simulated hydraulic shoulder (four drives, plant model, real time).
    Sim(can_shoulder::SimArgs),
    /// CAN: the controller (bring-up, SYNC, tracking of the sample trajectory or a file, safe stop).
    Run(can_shoulder::RunArgs),
    /// Trajectory files: generate a seeded multi-sine, check a file against the machine.
    #[command(subcommand)]
    Traj(traj::TrajCommand),
    /// Robust-stability check of computed torque (seed 001 §VI, eqs. 43-44).
    Robust(robust::RobustArgs),
    /// Fault-injection campaign on the simulated shoulder (in-process virtual bus).
    Campaign(campaign::CampaignArgs),
    /// Staged bring-up of a new machine (identify, configuration, sensors,
    /// force path and axis motions, hold, closed loop; docs/bringup.md).
    Bringup(bringup::BringupArgs),
}

/// Runs a parsed command line, writing its output to `out`.
pub fn run(cli: &Cli, out: &mut dyn std::io::Write) -> Result<()> {
    let params = Params::load_or_default(cli.params.as_deref())?;
    match &cli.command {
        Command::Kin(cmd) => kin::run(cmd, &params, cli.json, out),
        Command::Monitor(a) => {
            a.check()?;
            can::monitor(shoulder_bus::open(&cli.iface)?.as_mut(), a, out)
        }
        Command::Dump(a) => {
            a.check()?;
            can::dump(shoulder_bus::open(&cli.iface)?.as_mut(), a, out)
        }
        Command::SyncTiming(a) => sync_timing::run(&cli.iface, a, cli.json, out),
        Command::Replay(a) => {
            // The whole log is checked before the interface is opened.
            let log = can::load_replay(a)?;
            can::replay_log(shoulder_bus::open(&cli.iface)?.as_mut(), &log, a.speed, out)
        }
        Command::Send(a) => {
            let frame = can::parse_send(a)?;
            shoulder_bus::open(&cli.iface)?.send(&frame)?;
            Ok(())
        }
        Command::Scan(a) => tools::scan(&cli.iface, &params, a, cli.json, out),
        Command::Sdo(c) => tools::sdo(&cli.iface, &params, c, cli.json, out),
        Command::Nmt(a) => tools::nmt(&cli.iface, &params, a, cli.json, out),
        Command::Decode(a) => can::decode(a, cli.json, out),
        Command::Busload(a) => can::busload(a, cli.json, out),
        Command::Eds => eds::run(out),
        Command::Sim(a) => can_shoulder::sim(&cli.iface, &params, a, cli.json, out),
        Command::Run(a) => can_shoulder::run(&cli.iface, &params, a, cli.json, out),
        Command::Robust(args) => robust::run(args, &params, cli.json, out),
        Command::Campaign(a) => campaign::run(&params, a, cli.json, out),
        Command::Bringup(a) => bringup::run(&cli.iface, &params, a, cli.json, out),
        Command::Fk(cmd) => fk::run(cmd, &params, cli.json, out),
        Command::Traj(cmd) => traj::run(cmd, &params, cli.json, out),
        Command::Params => {
            let text = if cli.json {
                serde_json::to_string_pretty(&params).unwrap_or_default() + "\n"
            } else {
                params.to_toml()
            };
            write_out(out, &text)
        }
    }
}

/// Writes text to the output, mapping a closed pipe to an error.
pub fn write_out(out: &mut dyn std::io::Write, text: &str) -> Result<()> {
    out.write_all(text.as_bytes())
        .map_err(|source| crate::error::HostError::Io {
            path: PathBuf::from("<stdout>"),
            source,
        })
}
