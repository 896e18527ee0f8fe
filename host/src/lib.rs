//! shoulder-host: the std side of the Hydraulic Shoulder.
//!
//! The binary `host` is a thin shell over these modules; each command group
//! lives in its own module under [`cli`].

pub mod cli;
pub mod error;
pub mod learned;
pub mod params;

pub use error::HostError;
pub use params::Params;
