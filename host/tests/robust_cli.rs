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

#[test]
fn robust_report_follows_from_its_bounds() {
    let out = host(&[
        "robust", "--kp", "200", "--kv", "20", "--alpha", "0.5", "--json",
    ]);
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
    let (alpha, kp, kv): (f64, f64, f64) = (0.5, 200.0, 20.0);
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
    assert_eq!(r["robust"], Value::Bool(true));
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
