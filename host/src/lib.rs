//! shoulder-host: the std side of the Hydraulic Shoulder.
//!
//! The binary `host` is a thin shell over these modules; each command group
//! lives in its own module under [`cli`].

pub mod can;
pub mod cli;
pub mod error;
pub mod master_loop;
pub mod params;
pub mod shoulder_bus;
pub mod sim_drives;

pub use error::HostError;
pub use params::Params;
