//! shoulder-host: the std side of the Hydraulic Shoulder.
//!
//! The binary `host` is a thin shell over these modules; each command group
//! lives in its own module under [`cli`].

// `!(x > y)` is deliberate: it is true for NaN, which is the point.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod can;
pub mod cli;
pub mod error;
pub mod files;
pub mod learned;
pub mod lockstep;
pub mod master_loop;
pub mod params;
pub mod rt;
pub mod shoulder_bus;
pub mod sim_drives;

pub use error::HostError;
pub use params::Params;
