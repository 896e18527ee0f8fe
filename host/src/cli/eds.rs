//! `host eds`: the drive's electronic data sheet (CiA 306), written from
//! the object dictionary table by `shoulder_canopen::eds` (the same text as
//! the checked-in `can/shoulder-drive.eds`). `--json` does not apply: an
//! EDS is an INI text.

use crate::cli::write_out;
use crate::error::Result;

/// Prints the EDS.
pub fn run(out: &mut dyn std::io::Write) -> Result<()> {
    let mut text = String::new();
    // Writing into a String cannot fail.
    let _ = shoulder_canopen::eds::write(&mut text);
    write_out(out, &text)
}
