//! shoulder-host: the `host` command line of the Hydraulic Shoulder.
//!
//! Only the CLI lives here: argument parsing (shared parsers in
//! [`cli::args`]), one module per command group, output formatting. The work
//! is done by the library crates: `shoulder-core` (math), `shoulder-canopen`
//! (protocol), `shoulder-params` (parameter file), `shoulder-bus`
//! (transports, master loop), `shoulder-sim` (simulated shoulder, campaign)
//! and `shoulder-train` (learned FK).

// `!(x > y)` is deliberate: it is true for NaN, which is the point.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod cli;
pub mod error;

pub use error::HostError;
