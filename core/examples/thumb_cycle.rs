//! One control cycle as MCU firmware would link it, to measure its code
//! size on a Cortex-M4F/M7:
//!
//! ```text
//! cargo build -p shoulder-core --release --example thumb_cycle \
//!     --features thumb-example --target thumbv7em-none-eabihf
//! llvm-size target/thumbv7em-none-eabihf/release/examples/libthumb_cycle.a
//! ```
#![no_std]

use shoulder_core::control::Controller;
use shoulder_core::trajectory::DesiredState;
use shoulder_core::LegLengths;

/// One cycle: FK (closed form or least squares, per the controller's
/// settings), nominal model, control law, force distribution. Returns the
/// status flags packed in a byte.
#[no_mangle]
pub extern "C" fn shoulder_control_cycle(
    ctrl: &mut Controller<f32>,
    lengths: &[f32; 4],
    forces: &[f32; 4],
    desired: &DesiredState<f32>,
    setpoints: &mut [f32; 4],
) -> u8 {
    let out = ctrl.update(&LegLengths(*lengths), forces, desired);
    *setpoints = out.setpoints.0;
    let s = out.status;
    (s.fk_fallback as u8)
        | (s.limited as u8) << 1
        | (s.saturated as u8) << 2
        | (s.force_sensor_fault as u8) << 3
        | (s.fault as u8) << 4
}

#[cfg(not(test))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}
