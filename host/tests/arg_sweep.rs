//! Every numeric argument of every `host` command, enumerated from the
//! binary's help, with 0, -1, 1e-300, 1e300, NaN, inf, -inf and
//! 18446744073709551615: no panic, no hang, a refusal is one line naming
//! the argument, and a value no argument can mean is refused (issue 14;
//! the checks are in `common/sweep.rs`).

mod common;

use common::sweep;
use std::collections::BTreeMap;
use std::path::Path;

fn s(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

#[test]
fn every_numeric_argument_of_host_is_range_checked() {
    let exe = Path::new(env!("CARGO_BIN_EXE_host"));
    let dir = sweep::scratch("host");
    // Inputs the base invocations need: a small model, a candump log.
    let model = dir.join("m.fkm");
    let m = model.to_str().unwrap().to_string();
    let o = sweep::run(
        exe,
        &s(&[
            "fk",
            "train",
            "--model",
            "mlp",
            "--samples",
            "300",
            "--epochs",
            "2",
            "--hidden",
            "4",
            "--out",
            &m,
        ]),
        &dir,
    );
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    let log = dir.join("in.log");
    std::fs::write(&log, "(0.000000) vcan0 080#\n(0.001000) vcan0 701#05\n").unwrap();
    let l = log.to_str().unwrap().to_string();
    // A trajectory file for `traj check` (the sample trajectory as 100 Hz
    // samples, as `host traj sample` writes it).
    let traj = dir.join("t.csv");
    let out = std::process::Command::new(exe)
        .args(["traj", "sample"])
        .output()
        .expect("host traj sample");
    assert!(out.status.success(), "host traj sample failed");
    std::fs::write(&traj, &out.stdout).unwrap();
    let t = traj.to_str().unwrap().to_string();
    let models = dir.join("models");
    std::fs::create_dir_all(&models).unwrap();
    let md = models.to_str().unwrap().to_string();
    // Base invocations: the required arguments, and what keeps a run
    // with a valid value short (lockstep, small samples, one scenario).
    // CAN commands on a real interface use vcan9, which this machine lacks
    // (their arguments must be checked before the interface is opened).
    let base: BTreeMap<String, Vec<String>> = [
        ("kin ik", s(&["--theta", "0,0,0"])),
        ("kin fk", s(&["--lengths", "0.2877,0.2877,0.2877,0.2877"])),
        ("kin jacobian", s(&["--theta", "0,0,0"])),
        (
            "fk train",
            s(&[
                "--model",
                "mlp",
                "--samples",
                "300",
                "--epochs",
                "2",
                "--hidden",
                "4",
                "--out",
                "t.fkm",
            ]),
        ),
        ("fk eval", s(&["--model", &m])),
        (
            "fk sweep",
            s(&["--model", "mlp", "--samples", "300", "--epochs", "1"]),
        ),
        ("fk table", s(&["--models", &md])),
        ("fk export", s(&["--model", &m, "--rust", "m.rs"])),
        ("params", s(&[])),
        ("monitor", s(&["--iface", "vcan9"])),
        ("dump", s(&["--iface", "vcan9", "-o", "d.log"])),
        ("sync-timing", s(&["--iface", "vcan9", "--seconds", "0.1"])),
        ("replay", s(&["--iface", "virtual", &l])),
        ("send", s(&["--iface", "vcan9", "123#00"])),
        ("scan", s(&["--iface", "virtual", "--nodes", "1-4"])),
        ("sdo read", s(&["--iface", "virtual", "3", "1018:04"])),
        (
            "sdo write",
            s(&["--iface", "virtual", "3", "2000", "u16", "9000"]),
        ),
        ("nmt", s(&["--iface", "virtual", "stop"])),
        ("decode", s(&[&l])),
        ("busload", s(&[])),
        ("eds", s(&[])),
        ("sim", s(&["--iface", "vcan9"])),
        (
            "run",
            s(&["--iface", "virtual", "--lockstep", "--csv", "r.csv"]),
        ),
        ("robust", s(&[])),
        ("traj gen", s(&["--duration", "4"])),
        ("traj check", s(&[&t])),
        ("traj sample", s(&[])),
        ("campaign", s(&["--only", "baseline"])),
        ("bringup", s(&["--iface", "virtual", "--lockstep"])),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    // The positional numbers: node ids and the value of an SDO write.
    let positional = vec![
        (
            "NODE".to_string(),
            s(&["--iface", "virtual", "sdo", "read", "{}", "1018:04"]),
        ),
        (
            "NODE".to_string(),
            s(&[
                "--iface", "virtual", "sdo", "write", "{}", "2000", "u16", "1",
            ]),
        ),
        (
            "VALUE".to_string(),
            s(&[
                "--iface", "virtual", "sdo", "write", "3", "2000", "u16", "{}",
            ]),
        ),
        (
            "NODE".to_string(),
            s(&["--iface", "virtual", "nmt", "stop", "{}"]),
        ),
    ];
    let known = [
        "FILE", "FRAME", "NODE", "OBJECT", "TYPE", "VALUE", "COMMAND",
    ];
    let r = sweep::sweep(exe, &[], &base, &positional, &known, &dir);
    eprintln!(
        "{} runs; swept {} numeric arguments:",
        r.runs,
        r.swept.len()
    );
    for (c, o) in &r.swept {
        eprintln!("  {c}: {o}");
    }
    // Enumeration works: the arguments issue 14 names are among them.
    for (c, o) in [
        ("fk train", "centres"),
        ("replay", "speed"),
        ("campaign", "inject-at"),
        ("run", "rate"),
        ("kin ik", "theta"),
        ("bringup", "amplitude"),
    ] {
        assert!(
            r.swept.iter().any(|(a, b)| a == c && b == o),
            "{c} --{o} not swept"
        );
    }
    assert!(
        r.failures.is_empty(),
        "{} failures:\n{}",
        r.failures.len(),
        r.failures.join("\n")
    );
    let _ = std::fs::remove_dir_all(&dir);
}
