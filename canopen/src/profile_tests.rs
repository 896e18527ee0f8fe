//! The device profile (`crate::profile408`) in a drive, through its SDO
//! server and its PDOs: the power-on behaviour is the drive's before the
//! profile, the control word moves the state machine, HOLD follows the hold
//! set-point, a sensor fault goes to FAULT_DISABLED and needs a reset, the
//! modes other than the one supported are refused, the status word maps
//! into the TPDO. Expected values from the Moog ACV manual's figure 19
//! (status `RMHD`) and CiA 301 abort codes, not from the code.

use super::drive::{DriveCommand, DriveNode, DriveSample};
use super::fixture_tests::{bits, f, on, operational, read, write, NODE};
use super::CanFrame;
use embedded_can::Frame;
use std::vec::Vec;

/// The broadcast setpoint frame with `raw` (0.1 N) in drive 3's field.
fn setpoint(d: &mut DriveNode, raw: i16) {
    let b = raw.to_le_bytes();
    let _ = on(d, f(0x200, &[0, 0, 0, 0, b[0], b[1], 0, 0]));
}

fn force(d: &DriveNode) -> Option<f64> {
    match d.command::<f64>() {
        DriveCommand::Force(x) => Some(x),
        DriveCommand::Hold => None,
    }
}

fn close(a: Option<f64>, b: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() < 1e-9)
}

const RMHD_INIT: u32 = 0b1000;
const RMHD_DISABLED: u32 = 0b1001;
const RMHD_HOLD: u32 = 0b1011;
const RMHD_ACTIVE: u32 = 0b1111;
const RMHD_FAULT_DISABLED: u32 = 0b0001;

#[test]
fn power_on_is_active_and_follows_the_bus_setpoint_as_before() {
    let mut d = operational();
    assert_eq!(read(&mut d, 0x6040, 0), 0b0111);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_ACTIVE);
    assert_eq!(read(&mut d, 0x6042, 0), 1, "set-point via the bus");
    assert_eq!(read(&mut d, 0x6043, 0), 4);
    assert_eq!(read(&mut d, 0x6394, 2), 0x21, "newton (CiA 303-2)");
    assert_eq!(read(&mut d, 0x6394, 3) as u8 as i8, -1, "deci");
    setpoint(&mut d, 1000);
    assert!(close(force(&d), 100.0));
}

#[test]
fn the_control_word_moves_the_states_and_hold_uses_the_hold_setpoint() {
    let mut d = operational();
    setpoint(&mut d, 1000);
    // HOLD (D|H): the hold set-point (0 N at power-on), not the bus's.
    assert_eq!(write(&mut d, 0x6040, 0, 0b0011, 2), None);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_HOLD);
    assert!(close(force(&d), 0.0));
    assert_eq!(write(&mut d, 0x6394, 1, 150, 2), None);
    assert!(close(force(&d), 15.0));
    setpoint(&mut d, 500);
    assert!(close(force(&d), 15.0), "the bus set-point has no effect");
    // Within the force limit (0x2000, 0.1 N).
    assert_eq!(write(&mut d, 0x2000, 0, 100, 2), None);
    assert!(close(force(&d), 10.0));
    assert_eq!(write(&mut d, 0x2000, 0, 12_000, 2), None);
    // The hold set-point's range is the force's: +-2000 N.
    assert_eq!(write(&mut d, 0x6394, 1, 20_001, 2), Some(0x0609_0030));
    // ACTIVE again: the bus set-point.
    assert_eq!(write(&mut d, 0x6040, 0, 0b0111, 2), None);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_ACTIVE);
    setpoint(&mut d, 500);
    assert!(close(force(&d), 50.0));
    // DISABLED, INIT: the valve off, the drive holds the leg.
    assert_eq!(write(&mut d, 0x6040, 0, 0b0001, 2), None);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_DISABLED);
    setpoint(&mut d, 500);
    assert_eq!(force(&d), None);
    assert_eq!(write(&mut d, 0x6040, 0, 0, 2), None);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_INIT);
    assert_eq!(force(&d), None);
    // Straight back to ACTIVE (TR2, TR3, TR4 in turn).
    assert_eq!(write(&mut d, 0x6040, 0, 0b0111, 2), None);
    setpoint(&mut d, -70);
    assert!(close(force(&d), -7.0));
    // HOLD only acts while Operational.
    let _ = on(&mut d, f(0x000, &[0x80, NODE]));
    assert_eq!(write(&mut d, 0x6040, 0, 0b0011, 2), None);
    assert_eq!(force(&d), None);
}

#[test]
fn only_the_supported_modes_are_accepted() {
    let mut d = operational();
    for v in [0u32, 2, 0x7F, 0xFF] {
        assert_eq!(write(&mut d, 0x6042, 0, v, 1), Some(0x0609_0030), "{v}");
    }
    for v in [1u32, 2, 3, 5, 0x80] {
        assert_eq!(write(&mut d, 0x6043, 0, v, 1), Some(0x0609_0030), "{v}");
    }
    assert_eq!(write(&mut d, 0x6042, 0, 1, 1), None);
    assert_eq!(write(&mut d, 0x6043, 0, 4, 1), None);
    // The status word is read-only; the control word is 16 bits.
    assert_eq!(write(&mut d, 0x6041, 0, 0, 2), Some(0x0601_0002));
    assert_eq!(write(&mut d, 0x6040, 0, 7, 1), Some(0x0607_0010));
}

#[test]
fn a_sensor_fault_disables_until_reset() {
    let mut d = operational();
    setpoint(&mut d, 1000);
    let nan = DriveSample {
        position_m: f64::NAN,
        force_n: 0.0,
    };
    let out: Vec<CanFrame> = d
        .on_frame(&f(0x080, &[]), 0, &nan)
        .frames
        .into_iter()
        .collect();
    assert!(out
        .iter()
        .any(|g| g.raw_id() == 0x083 && g.data()[0..2] == [0x00, 0x50]));
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_FAULT_DISABLED);
    setpoint(&mut d, 1000);
    assert_eq!(force(&d), None);
    // The control word alone does not leave the fault.
    assert_eq!(write(&mut d, 0x6040, 0, 0b0111, 2), None);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_FAULT_DISABLED);
    // TR10: 0001, then R rising (1001).
    assert_eq!(write(&mut d, 0x6040, 0, 0b0001, 2), None);
    assert_eq!(write(&mut d, 0x6040, 0, 0b1001, 2), None);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_DISABLED);
    assert_eq!(write(&mut d, 0x6040, 0, 0b0111, 2), None);
    setpoint(&mut d, 1000);
    assert!(close(force(&d), 100.0));
}

#[test]
fn reset_node_restores_the_profile_reset_communication_keeps_it() {
    let mut d = operational();
    assert_eq!(write(&mut d, 0x6040, 0, 0b0011, 2), None);
    assert_eq!(write(&mut d, 0x6394, 1, 42, 2), None);
    let _ = on(&mut d, f(0x000, &[0x82, NODE]));
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_HOLD);
    assert_eq!(read(&mut d, 0x6394, 1), 42);
    let _ = on(&mut d, f(0x000, &[0x81, NODE]));
    assert_eq!(read(&mut d, 0x6040, 0), 0b0111);
    assert_eq!(read(&mut d, 0x6041, 0), RMHD_ACTIVE);
    assert_eq!(read(&mut d, 0x6394, 1), 0);
}

#[test]
fn the_status_word_maps_into_the_tpdo_and_the_control_word_into_the_rpdo() {
    let mut d = operational();
    // TPDO: counter 8, position 20, status 4, force 16, status word 16 = 64.
    assert_eq!(write(&mut d, 0x1800, 1, 0x8000_0183, 4), None);
    assert_eq!(write(&mut d, 0x1A00, 0, 0, 1), None);
    assert_eq!(write(&mut d, 0x1A00, 5, 0x6041_0010, 4), None);
    assert_eq!(write(&mut d, 0x1A00, 0, 5, 1), None);
    assert_eq!(write(&mut d, 0x1800, 1, 0x183, 4), None);
    // RPDO: the control word after the four forces does not fit 64 bits;
    // a 2-field layout: the control word, then this drive's setpoint.
    assert_eq!(write(&mut d, 0x1400, 1, 0x8000_0200, 4), None);
    assert_eq!(write(&mut d, 0x1600, 0, 0, 1), None);
    assert_eq!(write(&mut d, 0x1600, 1, 0x6040_0010, 4), None);
    assert_eq!(write(&mut d, 0x1600, 2, 0x2002_0010, 4), None);
    assert_eq!(write(&mut d, 0x1600, 0, 2, 1), None);
    assert_eq!(write(&mut d, 0x1400, 1, 0x303, 4), None);
    let _ = on(&mut d, f(0x303, &[0b0011, 0, 0xE8, 0x03]));
    assert_eq!(d.profile().control(), 0b0011);
    let out = on(&mut d, f(0x080, &[9]));
    let data = out[0].data();
    assert_eq!((out[0].raw_id(), data.len()), (0x183, 8));
    assert_eq!(bits(data, 0, 8), 9);
    assert_eq!(bits(data, 8, 20), 287_714);
    assert_eq!(bits(data, 48, 16), u64::from(RMHD_HOLD));
    let _ = on(&mut d, f(0x303, &[0b0111, 0, 0xE8, 0x03]));
    let out = on(&mut d, f(0x080, &[10]));
    assert_eq!(bits(out[0].data(), 48, 16), u64::from(RMHD_ACTIVE));
    assert!(close(force(&d), 100.0));
}
