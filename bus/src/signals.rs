//! The operator stop of the commands that drive the machine (`host run`,
//! `firmware-sim can`) or simulate it (`host sim`), for applications to
//! install (a library never installs it by itself): SIGINT (Ctrl-C), SIGTERM and SIGHUP become a
//! [`StopRequest`] for the loop. The handler is async-signal-safe: it only
//! stores the signal number and adds one to the request (lock-free
//! atomics). The first signal asks for the orderly stop (the safe stop:
//! ramp to hold, NMT stop, the drives' confirmation, every output
//! written); a second one for the stop at once (NMT stop still sent); a
//! third ends the process at once (`_exit`, exit code 128 + signal).
//!
//! Exit codes after an operator stop: 128 + the signal, as a shell reports
//! a process killed by it: 130 (SIGINT), 143 (SIGTERM), 129 (SIGHUP).

use crate::master_loop::StopRequest;
use std::sync::atomic::{AtomicI32, Ordering};

/// The request the signal handler sets.
pub static STOP: StopRequest = StopRequest::new();
/// The last signal received (0: none).
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::SeqCst);
    STOP.request();
    if STOP.count() >= 3 {
        // SAFETY: _exit is async-signal-safe.
        unsafe { libc::_exit(128 + sig) }
    }
}

/// Installs the handler for SIGINT, SIGTERM and SIGHUP.
pub fn install() {
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: a zeroed sigaction is valid; the handler only stores to
        // atomics (and calls _exit), which is async-signal-safe.
        unsafe {
            let mut sa: libc::sigaction = std::mem::zeroed();
            sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
            sa.sa_flags = libc::SA_RESTART;
            libc::sigemptyset(&mut sa.sa_mask);
            libc::sigaction(sig, &sa, std::ptr::null_mut());
        }
    }
}

/// The signal that asked for the stop, if one did.
pub fn received() -> Option<i32> {
    match SIGNAL.load(Ordering::SeqCst) {
        0 => None,
        s => Some(s),
    }
}

/// `SIGINT`, `SIGTERM`, `SIGHUP` (or `signal N`).
pub fn name(sig: i32) -> String {
    match sig {
        libc::SIGINT => "SIGINT".into(),
        libc::SIGTERM => "SIGTERM".into(),
        libc::SIGHUP => "SIGHUP".into(),
        s => format!("signal {s}"),
    }
}
