//! The signals between the controller and the machine: the force setpoints
//! the controller hands to the four drives and the sensor readings it gets
//! back. The simulated machine that consumes and produces them lives in the
//! `shoulder-plant` crate; a real machine speaks them over CAN.

use crate::kinematics::LegLengths;
use crate::real::Real;
use nalgebra::Vector4;

/// Force setpoints of the four drives, legs 1..4 (N). Positive pushes the
/// leg longer.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ForceSetpoints<T>(pub [T; 4]);

impl<T: Real> ForceSetpoints<T> {
    /// All four setpoints zero.
    pub fn zero() -> Self {
        ForceSetpoints([T::zero(); 4])
    }
    /// The setpoints as a vector.
    pub fn to_vector(&self) -> Vector4<T> {
        Vector4::from(self.0)
    }
    /// Largest absolute setpoint (N).
    pub fn max_abs(&self) -> T {
        self.0.iter().fold(T::zero(), |m, f| m.max(f.abs()))
    }
    /// `true` when all four are finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|f| f.finite())
    }
}

/// One sample of every sensor of the machine: what the controller sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorReadings<T> {
    /// Simulated time of the sample (s).
    pub time: f64,
    /// LVDT leg lengths (m), noisy and quantised.
    pub lengths: LegLengths<T>,
    /// Measured actuator forces (N), noisy and quantised.
    pub forces: [T; 4],
}
