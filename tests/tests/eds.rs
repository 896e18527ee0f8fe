//! The EDS (CiA 306) of the drives: the checked-in `can/shoulder-drive.eds`
//! is the one `shoulder_canopen::eds` writes from the object dictionary
//! (so `host eds` prints it), and python-canopen's EDS importer reads from
//! it what a running drive does (`can/eds_check.py`, when python3 has
//! `canopen`).

use shoulder_tests::python::{drive_stdio, python_canopen, run_script, workspace};

#[test]
fn the_checked_in_eds_is_the_generated_one() {
    let path = workspace().join("can/shoulder-drive.eds");
    let file = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path:?}: {e}"));
    let mut generated = String::new();
    shoulder_canopen::eds::write(&mut generated).unwrap();
    if file != generated {
        let line = file
            .lines()
            .zip(generated.lines())
            .position(|(a, b)| a != b)
            .map_or(file.lines().count().min(generated.lines().count()), |i| i);
        panic!(
            "can/shoulder-drive.eds differs from the generated EDS from line {} \
             (regenerate: cargo run -p shoulder-host -- eds > can/shoulder-drive.eds)",
            line + 1
        );
    }
    // Spot checks against CiA 306 and the table, independent of the writer.
    for want in [
        "[1018sub4]\nParameterName=Serial number\nObjectType=0x7\nDataType=0x0007\nAccessType=ro\nDefaultValue=$NODEID+0x3E8\n",
        "[1A00sub2]\nParameterName=Application object\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x20040014\n",
        "[1400sub1]\nParameterName=COB-ID used by RPDO\nObjectType=0x7\nDataType=0x0007\nAccessType=rw\nDefaultValue=0x00000200\n",
    ] {
        assert!(file.contains(want), "missing:\n{want}");
    }
}

#[test]
fn python_canopen_reads_the_eds_as_the_drive_behaves() {
    if let Err(why) = python_canopen() {
        println!("skipped: {why}");
        return;
    }
    let eds = workspace().join("can/shoulder-drive.eds");
    run_script("eds_check.py", &[&eds, &drive_stdio()]);
}
