//! python-canopen (a CiA 301 master nobody here wrote) against one drive
//! (`tests/examples/drive_stdio.rs`): `can/python_canopen_check.py`, run
//! when python3 has `canopen` (skipped with the reason printed otherwise).
//! SDO (expedited, segmented, aborts), the PDO mapping read with
//! `tpdo.read()`/`rpdo.read()`, the standard SYNC decoded through it, a
//! remapped TPDO, EMCY and the error history, silence in Stopped.

use shoulder_tests::python::{drive_stdio, python_canopen, run_script, workspace};

#[test]
fn python_canopen_as_master_against_a_drive() {
    if let Err(why) = python_canopen() {
        println!("skipped: {why}");
        return;
    }
    let eds = workspace().join("can/shoulder-drive.eds");
    run_script("python_canopen_check.py", &[&drive_stdio(), &eds]);
}
