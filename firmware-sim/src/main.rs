//! firmware-sim: runs the core as the firmware would (filled by the control issue).

fn main() {
    println!("firmware-sim: closed-loop simulation arrives with the control issue");
}
