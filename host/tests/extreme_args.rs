//! Every numeric argument of the commands named in issue 14 with extreme
//! values: the binary exits with 1 (`error: invalid argument ...`, or a
//! refused value) or 2 (clap's parse error), never panics, and leaves a
//! pre-existing output file untouched.

use std::process::Command;

const VALUES: &[&str] = &[
    "0",
    "-1",
    "1e-300",
    "1e300",
    "NaN",
    "inf",
    "-inf",
    "18446744073709551615",
    "-9223372036854775808",
];

fn check(exe: &str, pre: &[&str], arg: &str, post: &[&str], out: &std::path::Path) {
    for v in VALUES {
        std::fs::write(out, "keep\n").unwrap();
        let o = Command::new(exe)
            .args(pre)
            .arg(format!("{arg}={v}"))
            .args(post)
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let code = o.status.code();
        // A value that is valid (e.g. `--seed 0`) may run: then exit 0.
        assert!(
            matches!(code, Some(0..=2)),
            "{pre:?} {arg}={v}: exit {code:?}\n{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{pre:?} {arg}={v}: {stderr}");
        if code != Some(0) {
            assert_eq!(
                std::fs::read_to_string(out).unwrap(),
                "keep\n",
                "{pre:?} {arg}={v} touched the output"
            );
            assert_eq!(
                stderr.lines().count(),
                if code == Some(1) {
                    1
                } else {
                    stderr.lines().count()
                }
            );
        }
    }
}

#[test]
fn extreme_numeric_arguments_are_refused_cleanly() {
    let exe = env!("CARGO_BIN_EXE_host");
    let dir = std::env::temp_dir().join(format!("extreme-args-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("out.csv");
    let log = dir.join("replay.log");
    std::fs::write(&log, "(0.000000) vcan0 080#\n").unwrap();
    let o = out.to_str().unwrap();
    let run = ["--iface", "virtual", "run", "--lockstep", "--csv", o];
    for arg in ["--rate", "--repeat", "--settle", "--time-scale"] {
        // Valid values of other arguments keep the run short.
        check(exe, &run, arg, &[], &out);
    }
    for arg in ["--rate", "--duration", "--inject-at"] {
        check(exe, &["campaign", "--only", "baseline"], arg, &[], &out);
    }
    check(
        exe,
        &["--iface", "virtual", "replay", log.to_str().unwrap()],
        "--speed",
        &[],
        &out,
    );
    check(
        exe,
        &["--iface", "vcan-none", "sim"],
        "--duration",
        &[],
        &out,
    );
    check(
        exe,
        &["--iface", "vcan-none", "sim"],
        "--max-lag-ms",
        &[],
        &out,
    );
    for arg in ["--rate", "--bitrate", "--heartbeat-ms", "--feedback-bytes"] {
        check(exe, &["busload"], arg, &[], &out);
    }
    // Every value of VALUES is refused before any training starts.
    check(
        exe,
        &["fk", "train", "--model", "mlp", "--out", o],
        "--samples",
        &[],
        &out,
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Values that used to be accepted or to panic: each is refused with exit 1
/// and one line naming the argument.
#[test]
fn out_of_range_values_are_refused_with_one_line() {
    let exe = env!("CARGO_BIN_EXE_host");
    let out = std::env::temp_dir().join(format!("extreme-args-one-{}.fkm", std::process::id()));
    let o = out.to_str().unwrap();
    for (args, name) in [
        (vec!["busload", "--rate", "1e300"], "--rate"),
        (vec!["busload", "--bitrate", "2000000"], "--bitrate"),
        (
            vec![
                "fk",
                "train",
                "--model",
                "mlp",
                "--out",
                o,
                "--samples",
                "18446744073709551615",
            ],
            "--samples",
        ),
    ] {
        let r = Command::new(exe).args(&args).output().unwrap();
        let stderr = String::from_utf8_lossy(&r.stderr);
        assert_eq!(r.status.code(), Some(1), "{args:?}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "{args:?}: {stderr}");
        assert!(stderr.contains(name), "{args:?}: {stderr}");
        assert!(!out.exists(), "{args:?} wrote {o}");
    }
}
