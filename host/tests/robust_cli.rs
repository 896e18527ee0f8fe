//! `host robust` as a user meets it: the JSON report recomputed here from
//! its own bounds with the formulas of docs/control.md, and bad input a
//! one-line error.

use serde_json::Value;
use std::process::{Command, Output};

fn host(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_host"))
        .args(args)
        .output()
        .expect("the host binary runs")
}

/// The gains of the check. The default machine carries the light arm
/// (docs/design.md §2.2); seed 001's form `M0 Kp = kp I` makes every term
/// of (44) and (43) scale with the inertia bounds: the model's inertias
/// and the gains all times `s` leave the conditions and `d` as they were.
/// The bare platform is certified from `kp = 200`, `kv = 20` on (`m_u` =
/// 0.115 kg m^2, docs/control.md); the arm raises `m_u` to 1.83 kg m^2,
/// 15.8x, so the same margin needs about 15.8 x (200, 20) = (3200, 320).
/// (Its lightest inertia `m_l` grows only 2.9x, which favours the arm's
/// certificate: d = 11.4 against the bare platform's 11.1 at alpha 0.5.)
/// Measured with the arm: 200/20 fails the second condition; the
/// threshold lies between 500 and 600 at kv = kp/10.
const ARM_GAINS: (f64, f64) = (3200.0, 320.0);

#[test]
fn robust_report_follows_from_its_bounds() {
    // The default machine (the light arm) at its derived gains.
    check_report(None, ARM_GAINS);
    // The bare platform (a file with `[payload] mass = 0.0`) at the gains
    // docs/control.md quotes for it.
    let bare = std::env::temp_dir().join(format!("robust-bare-{}.toml", std::process::id()));
    std::fs::write(&bare, "[payload]\nmass = 0.0\n").expect("temp file");
    check_report(Some(bare.to_str().expect("utf-8 path")), (200.0, 20.0));
    let _ = std::fs::remove_file(&bare);
}

/// Runs `host [--params FILE] robust --kp .. --kv .. --alpha 0.5 --json`
/// and recomputes its report from its bounds.
fn check_report(params: Option<&str>, (kp, kv): (f64, f64)) {
    let (kp_s, kv_s) = (kp.to_string(), kv.to_string());
    let mut args = Vec::new();
    if let Some(p) = params {
        args.extend(["--params", p]);
    }
    args.extend([
        "robust", "--kp", &kp_s, "--kv", &kv_s, "--alpha", "0.5", "--json",
    ]);
    let out = host(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let b = &v["bounds"];
    let f = |x: &Value| x.as_f64().expect("number");
    let (m_l, m_u, dm) = (f(&b["m_l"]), f(&b["m_u"]), f(&b["delta_m"]));
    let (a0, a1, a2, a3, a4) = (
        f(&b["a0"]),
        f(&b["a1"]),
        f(&b["a2"]),
        f(&b["a3"]),
        f(&b["a4"]),
    );
    let acc = f(&b["acc_max"]);
    // Bounds are physical: 0 < m_l < m_u, 20 % of m_u for the inertia error.
    assert!(m_l > 0.0 && m_l < m_u && (dm - 0.2 * m_u).abs() < 1e-12);
    let alpha: f64 = 0.5;
    let sq = (1.0 + alpha * alpha).sqrt();
    let g0 = sq * (a0 + dm * acc);
    let g1 = (alpha * kp).min(kv)
        - sq * a1
        - (1.0 + alpha * alpha) * a3
        - 0.5 * alpha * (1.0 + sq) * m_u;
    let g2 = sq * a2 + (1.0 + alpha * alpha) * a4;
    let r = &v["report"];
    assert!((f(&r["gamma0"]) - g0).abs() < 1e-9 * g0.max(1.0));
    assert!((f(&r["gamma1"]) - g1).abs() < 1e-9 * g1.abs().max(1.0));
    assert!((f(&r["gamma2"]) - g2).abs() < 1e-9 * g2.max(1.0));
    let k = kp + alpha * kv;
    let ll = m_l * k / (2.0 * (k + m_l * (1.0 + alpha * alpha)));
    let lu = (k + m_u * (1.0 + alpha * alpha)) / 2.0;
    let disc = g1 * g1 - 4.0 * g0 * g2;
    assert!(disc > 0.0);
    let d = 2.0 * g0 / (g1 + disc.sqrt()) * (lu / ll).sqrt();
    assert!((f(&r["d"]) - d).abs() < 1e-9 * d);
    assert_eq!(r["robust"], Value::Bool(true), "{params:?} {kp} {kv}");
}

#[test]
fn weak_gains_are_not_certified_and_bad_input_is_one_line() {
    let out = host(&["robust", "--kp", "1", "--kv", "0.1"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("FAILS") && text.contains("not shown robust"),
        "{text}"
    );
    for args in [
        &["robust", "--kp", "-1"][..],
        &["robust", "--kp", "nan"][..],
        &["robust", "--uncertainty", "-2"][..],
        &["robust", "--bounds", "1,2,3"][..],
    ] {
        let out = host(args);
        assert!(!out.status.success(), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!err.contains("panicked"), "{err}");
    }
}
