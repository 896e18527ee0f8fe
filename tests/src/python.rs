//! Running the python-canopen checks of `can/` from Rust tests: they run
//! when `python3` can import `canopen` and `can` (PyPI `canopen`, which
//! brings `python-can`), and are skipped with a printed reason otherwise.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The workspace root.
pub fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from(".."))
}

/// `Ok(())` when `python3` imports `canopen` and `can`, else why not. Run
/// outside the workspace: its `canopen/` folder would shadow the module.
///
/// With `SHOULDER_REQUIRE_PYTHON=1` (set by `.ci/run`, which installs the
/// two packages) a missing module is a failure, not a skip, so that CI
/// cannot pass these checks by skipping them.
pub fn python_canopen() -> Result<(), String> {
    let found = find_python_canopen();
    if let Err(why) = &found {
        if std::env::var("SHOULDER_REQUIRE_PYTHON").as_deref() == Ok("1") {
            panic!("SHOULDER_REQUIRE_PYTHON=1, but {why}");
        }
    }
    found
}

fn find_python_canopen() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import canopen, can"])
        .current_dir(std::env::temp_dir())
        .output()
        .map_err(|e| format!("no python3 ({e})"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "python3 cannot import canopen ({}); pip install canopen",
            String::from_utf8_lossy(&out.stderr)
                .trim()
                .lines()
                .last()
                .unwrap_or("")
        ))
    }
}

/// The `drive_stdio` example, built with cargo when it is not beside the
/// test binary.
pub fn drive_stdio() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    // target/<profile>/deps/<test> -> target/<profile>/examples/drive_stdio
    let examples = exe
        .parent()
        .and_then(Path::parent)
        .map(|p| p.join("examples"))
        .expect("a target folder");
    let path = examples.join("drive_stdio");
    if !path.exists() {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args(["build", "-p", "shoulder-tests", "--example", "drive_stdio"])
            .current_dir(workspace())
            .status()
            .expect("cargo runs");
        assert!(status.success(), "building drive_stdio");
    }
    path
}

/// Runs `python3 can/<script> ARGS` outside the workspace; panics with its
/// output when it fails, prints it otherwise.
pub fn run_script(script: &str, args: &[&Path]) {
    let out = Command::new("python3")
        .arg(workspace().join("can").join(script))
        .args(args)
        .current_dir(std::env::temp_dir())
        .output()
        .expect("python3 runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "{script} failed ({}):\n{stdout}\n{stderr}",
        out.status
    );
}
