//! The `host` command line. Each command group has its own module; this one
//! only holds the top-level parser and the dispatch.

pub mod fk;
pub mod fk_fixed;
pub mod kin;
pub mod robust;

use crate::error::Result;
use crate::params::Params;
use clap::{Parser, Subcommand};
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
    /// Robust-stability check of computed torque (seed 001 §VI, eqs. 43-44).
    Robust(robust::RobustArgs),
}

/// Runs a parsed command line, writing its output to `out`.
pub fn run(cli: &Cli, out: &mut dyn std::io::Write) -> Result<()> {
    let params = Params::load_or_default(cli.params.as_deref())?;
    match &cli.command {
        Command::Kin(cmd) => kin::run(cmd, &params, cli.json, out),
        Command::Robust(args) => robust::run(args, &params, cli.json, out),
        Command::Fk(cmd) => fk::run(cmd, &params, cli.json, out),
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
