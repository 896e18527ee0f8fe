//! `host bringup` (issue 14) against the simulated shoulder, in-process and
//! in lockstep: a correctly wired machine passes every stage; each
//! miswiring stops the procedure at the stage that can see it, with the
//! cause named (which legs or nodes, sign, offset or scale). The truth is
//! the fault that was injected (`--miswire`), not the procedure's output.

use clap::Parser;
use serde_json::Value;
use shoulder_host::cli::{run, Cli};

/// Runs `host --iface virtual --json bringup --lockstep ARGS`: the JSON
/// report and whether the command succeeded.
fn bringup(args: &[&str]) -> (Value, Result<(), String>) {
    let argv = [
        "host",
        "--iface",
        "virtual",
        "--json",
        "bringup",
        "--lockstep",
    ];
    let cli = Cli::try_parse_from(argv.iter().chain(args)).expect("arguments parse");
    let mut out = Vec::new();
    let r = run(&cli, &mut out).map_err(|e| e.to_string());
    let text = String::from_utf8(out).expect("utf-8");
    let v: Value = serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{e}: {text}"));
    (v, r)
}

fn stage_numbers(v: &Value) -> Vec<u64> {
    v["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .map(|s| s["stage"].as_u64().expect("number"))
        .collect()
}

/// The failed stage: its number, cause kind, legs and text.
fn failure(v: &Value) -> (u64, String, Vec<u64>, String) {
    let s = v["stages"]
        .as_array()
        .expect("stages")
        .iter()
        .find(|s| s["passed"] == false)
        .unwrap_or_else(|| panic!("no stage failed: {v}"));
    let c = &s["cause"];
    (
        s["stage"].as_u64().expect("number"),
        c["kind"].as_str().expect("kind").to_string(),
        c["legs"]
            .as_array()
            .expect("legs")
            .iter()
            .map(|l| l.as_u64().expect("leg"))
            .collect(),
        s["detail"].as_str().expect("detail").to_string(),
    )
}

#[test]
fn a_correct_machine_passes_every_stage_and_ends_stopped() {
    let (v, r) = bringup(&[]);
    assert!(r.is_ok(), "{r:?}: {v}");
    assert_eq!(v["passed"], true, "{v}");
    // Stage 4 (sensors at rest) comes before the first motion (3).
    assert_eq!(stage_numbers(&v), vec![1, 2, 4, 3, 5, 6]);
    assert!(v["stages"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s["passed"] == true));
    assert_eq!(v["stop_confirmed"], true);
    // Stage 3's scale estimates of a correct machine: 1 within 2 % (noise
    // and tracking lag; the limit is 5 %).
    let axes = &v["stages"][3]["figures"]["axes"];
    let scales = axes[3]["scale_estimates"].as_array().expect("scales");
    for s in scales {
        let s = s.as_f64().unwrap();
        assert!((s - 1.0).abs() < 0.02, "{s}");
    }
}

/// Each fault, the stage that must catch it, the cause and the legs (or
/// nodes), and a word the message must contain.
#[test]
fn every_miswiring_stops_at_its_stage_with_the_cause_named() {
    let cases: [(&str, u64, &str, &[u64], &str); 12] = [
        (
            "nodes-swapped:1,2",
            1,
            "nodes-swapped",
            &[1, 2],
            "nodes 1 and 2 swapped",
        ),
        (
            "nodes-swapped:2,4",
            1,
            "nodes-swapped",
            &[2, 4],
            "nodes 2 and 4 swapped",
        ),
        ("lvdt-offset:2:0.005", 4, "lvdt-offset", &[2], "+5.00 mm"),
        ("lvdt-offset:4:-0.003", 4, "lvdt-offset", &[4], "-3.00 mm"),
        (
            "legs-swapped:1,2",
            3,
            "legs-swapped",
            &[1, 2],
            "legs 1 and 2 swapped",
        ),
        (
            "legs-swapped:2,4",
            3,
            "legs-swapped",
            &[2, 4],
            "legs 2 and 4 swapped",
        ),
        (
            "force-inverted:3",
            3,
            "force-inverted",
            &[3],
            "drive 3: force sign inverted",
        ),
        (
            "force-inverted:1",
            3,
            "force-inverted",
            &[1],
            "drive 1: force sign inverted",
        ),
        (
            "stuck:3",
            3,
            "stuck",
            &[3],
            "drive 3 does not follow its setpoint",
        ),
        (
            "stuck:2",
            3,
            "stuck",
            &[2],
            "drive 2 does not follow its setpoint",
        ),
        (
            "lvdt-scale:4:1.1",
            3,
            "lvdt-scale",
            &[4],
            "leg 4: LVDT scale error",
        ),
        (
            "lvdt-scale:2:0.9",
            3,
            "lvdt-scale",
            &[2],
            "leg 2: LVDT scale error",
        ),
    ];
    for (fault, stage, kind, legs, words) in cases {
        let (v, r) = bringup(&["--miswire", fault]);
        let err = r.expect_err(fault);
        assert!(err.contains(&format!("stage {stage}")), "{fault}: {err}");
        assert_eq!(v["passed"], false, "{fault}");
        let (s, k, l, detail) = failure(&v);
        assert_eq!(
            (s, k.as_str(), l.as_slice()),
            (stage, kind, legs),
            "{fault}: {detail}"
        );
        assert!(detail.contains(words), "{fault}: {detail}");
        // The procedure stopped at the failed stage and ended safe.
        assert_eq!(*stage_numbers(&v).last().unwrap(), stage, "{fault}");
        assert_eq!(v["stop_confirmed"], true, "{fault}");
    }
}

#[test]
fn the_scale_and_offset_found_are_the_injected_ones() {
    for (fault, leg, scale) in [
        ("lvdt-scale:4:1.1", 4usize, 1.1),
        ("lvdt-scale:1:0.92", 1, 0.92),
    ] {
        let (v, _) = bringup(&["--miswire", fault]);
        let stage = v["stages"].as_array().unwrap().last().unwrap().clone();
        let est = stage["figures"]["axes"][3]["scale_estimates"][leg - 1]
            .as_f64()
            .expect("estimate");
        assert!((est - scale).abs() < 0.02 * scale, "{fault}: {est}");
    }
    let (v, _) = bringup(&["--miswire", "lvdt-offset:3:0.004"]);
    let dev = &v["stages"][2]["figures"]["deviation_from_rest_m"];
    assert!((dev[2].as_f64().unwrap() - 0.004).abs() < 1e-4, "{dev}");
}

#[test]
fn a_scale_error_inside_the_tolerance_passes() {
    // 3 % is inside the documented 5 % (docs/bringup.md).
    let (v, r) = bringup(&["--miswire", "lvdt-scale:1:1.03"]);
    assert!(r.is_ok(), "{r:?}: {v}");
}

#[test]
fn bad_miswire_arguments_are_refused_before_the_bus() {
    for bad in [
        "stuck:5",
        "legs-swapped:2,2",
        "lvdt-offset:1:0.5",
        "lvdt-scale:1:nan",
        "cut:1",
    ] {
        let cli = Cli::try_parse_from([
            "host",
            "--iface",
            "virtual",
            "bringup",
            "--lockstep",
            "--miswire",
            bad,
        ])
        .unwrap();
        let e = run(&cli, &mut Vec::new()).expect_err(bad).to_string();
        assert!(e.contains("--miswire"), "{bad}: {e}");
    }
    // A miswiring needs the simulated machine.
    let cli = Cli::try_parse_from([
        "host",
        "--iface",
        "vcan9",
        "bringup",
        "--miswire",
        "stuck:1",
    ])
    .unwrap();
    let e = run(&cli, &mut Vec::new())
        .expect_err("real iface")
        .to_string();
    assert!(e.contains("--iface virtual"), "{e}");
}
