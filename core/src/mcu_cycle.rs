//! One control cycle as MCU firmware would link it (feature `mcu-cycle`),
//! to measure its code size on a Cortex-M4F/M7; see `docs/control.md`.

use crate::control::Controller;
use crate::trajectory::DesiredState;
use crate::LegLengths;

/// One cycle in `f32`: FK (per the controller's settings), nominal model,
/// control law, force distribution. Writes the setpoints and returns the
/// status flags packed in a byte (bit 0 FK fallback, 1 limited, 2
/// saturated, 3 force sensor fault, 4 fault).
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

#[cfg(all(not(test), not(feature = "std")))]
#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    loop {}
}
