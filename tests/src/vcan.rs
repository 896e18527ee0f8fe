//! Helpers of the real-SocketCAN test tier (feature `vcan_tests`).
//!
//! These tests run inside the VM of `scripts/vcan-vm.sh`, where the kernel
//! has CAN, `vcan0` is up, can-utils are on the `PATH` and the workspace is
//! mounted at its host path. See docs/vcan-vm.md.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use socketcan::{CanFrame, EmbeddedFrame, ExtendedId, Id, StandardId};

use crate::candump::{LogFrame, LogRecord};

/// Panic with a clear message unless interface `name` exists (i.e. the test
/// runs inside the VM, or on a machine with vcan).
pub fn require_iface(name: &str) {
    if !Path::new("/sys/class/net").join(name).exists() {
        panic!(
            "no CAN interface {name}: the vcan tests run inside the test VM, \
             use scripts/vcan-tests.sh (see docs/vcan-vm.md)"
        );
    }
}

/// Run a command to completion; panic with its output if it fails.
pub fn run(cmd: &mut Command) -> String {
    let out = cmd
        .output()
        .unwrap_or_else(|e| panic!("cannot start {cmd:?}: {e}"));
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{cmd:?} failed ({}): {}{}",
        out.status,
        text,
        String::from_utf8_lossy(&out.stderr)
    );
    text
}

/// Kills the child on drop, so a failing assertion leaves no orphan process
/// in the VM.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Sends `kill -SIG` (e.g. `"TERM"`, `"INT"`) to `child` as an operator's
/// Ctrl-C or a service manager would, and waits up to `limit` for it to
/// exit; panics naming the signal if it is still running then.
pub fn signal_and_wait(child: &mut Child, sig: &str, limit: Duration) -> std::process::ExitStatus {
    let pid = child.id().to_string();
    let killed = Command::new("kill")
        .args([&format!("-{sig}"), &pid])
        .status();
    assert!(killed.is_ok_and(|s| s.success()), "kill -{sig} {pid}");
    let t = Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("wait for the child") {
            return s;
        }
        assert!(
            t.elapsed() < limit,
            "pid {pid} still running {} s after SIG{sig}",
            limit.as_secs()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A vcan interface of its own for one test, so tests running in parallel
/// never see each other's frames. Deleted on drop.
pub struct Vcan {
    name: String,
}

impl Vcan {
    /// Create and bring up a fresh vcan interface named after `tag`.
    pub fn new(tag: &str) -> Vcan {
        static NEXT: AtomicU32 = AtomicU32::new(0);
        require_iface("vcan0");
        let n = NEXT.fetch_add(1, Ordering::Relaxed);
        // Interface names are at most 15 bytes.
        let name: String = format!("vt{n}{tag}").chars().take(15).collect();
        run(Command::new("ip").args(["link", "add", "dev", &name, "type", "vcan"]));
        run(Command::new("ip").args(["link", "set", "up", &name]));
        Vcan { name }
    }

    /// The interface name.
    pub fn name(&self) -> &str {
        &self.name
    }
}

impl Drop for Vcan {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["link", "del", "dev", &self.name])
            .status();
    }
}

/// A SocketCAN frame from a plain [`LogFrame`].
pub fn to_socketcan(f: &LogFrame) -> CanFrame {
    let id: Id = if f.extended {
        ExtendedId::new(f.id).expect("29-bit id").into()
    } else {
        StandardId::new(f.id as u16).expect("11-bit id").into()
    };
    let frame = if f.remote {
        CanFrame::new_remote(id, f.dlc as usize)
    } else {
        CanFrame::new(id, &f.data)
    };
    frame.expect("valid classic frame")
}

/// A plain [`LogFrame`] from a received SocketCAN frame.
pub fn from_socketcan(f: &CanFrame) -> LogFrame {
    let (id, extended) = match f.id() {
        Id::Standard(s) => (u32::from(s.as_raw()), false),
        Id::Extended(e) => (e.as_raw(), true),
    };
    let frame = if f.is_remote_frame() {
        LogFrame::remote(id, extended, f.dlc() as u8)
    } else {
        LogFrame::data(id, extended, f.data())
    };
    let mut frame = frame.expect("socketcan frames are classic frames");
    frame.error = matches!(f, CanFrame::Error(_));
    frame
}

/// A binary of the workspace built for the same target and profile as the
/// running test binary (`target/[<triple>/]<profile>/<name>`): the way a VM
/// test starts, say, the `host` binary. `scripts/vcan-tests.sh` builds the
/// workspace binaries before the tests. `SHOULDER_BIN_DIR` overrides the
/// directory.
pub fn workspace_bin(name: &str) -> PathBuf {
    let dir = match std::env::var_os("SHOULDER_BIN_DIR") {
        Some(d) => PathBuf::from(d),
        None => {
            let exe = std::env::current_exe().expect("path of the test binary");
            // <profile>/deps/<test-binary>
            exe.parent()
                .and_then(Path::parent)
                .expect("test binary lives in <profile>/deps")
                .to_path_buf()
        }
    };
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} not built: build it with the same profile, --target and RUSTFLAGS as \
         the tests (scripts/vcan-tests.sh does)",
        path.display()
    );
    path
}

/// `candump -L` running as a child process, its lines collected by a thread.
pub struct Candump {
    child: Child,
    lines: Receiver<String>,
    reader: Option<JoinHandle<()>>,
    seen: Vec<String>,
}

impl Candump {
    /// Start `candump -L <iface>` (plus `extra` arguments, e.g. filters).
    pub fn start(iface: &str, extra: &[&str]) -> Candump {
        let mut child = Command::new("candump")
            .arg("-L")
            .arg(iface)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start candump (can-utils in the VM?): {e}"));
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines() {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Candump {
            child,
            lines,
            reader: Some(reader),
            seen: Vec::new(),
        }
    }

    /// Wait until the lines logged so far satisfy `pred` (true) or
    /// `timeout` passes (false). Every line read is kept for [`Candump::stop`].
    pub fn wait_until(&mut self, timeout: Duration, pred: impl Fn(&[String]) -> bool) -> bool {
        let deadline = Instant::now() + timeout;
        loop {
            if pred(&self.seen) {
                return true;
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) => self.seen.push(line),
                Err(RecvTimeoutError::Timeout) | Err(RecvTimeoutError::Disconnected) => {
                    return false
                }
            }
        }
    }

    /// Stop candump and return every line it logged.
    pub fn stop(mut self) -> Vec<String> {
        let _ = self.child.kill();
        let _ = self.child.wait();
        if let Some(r) = self.reader.take() {
            let _ = r.join();
        }
        self.seen.extend(self.lines.try_iter());
        std::mem::take(&mut self.seen)
    }

    /// Parse logged lines; panic on a line that is not candump `-L` syntax.
    pub fn parse(lines: &[String]) -> Vec<LogRecord> {
        lines
            .iter()
            .map(|l| LogRecord::parse(l).unwrap_or_else(|e| panic!("candump line: {e}")))
            .collect()
    }
}

impl Drop for Candump {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
