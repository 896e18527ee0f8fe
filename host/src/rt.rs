//! Real-time settings of the calling thread (Linux): timer slack and,
//! optionally, the `SCHED_FIFO` policy.
//!
//! A control loop that sleeps until its next cycle wakes up late by the
//! timer slack (50 µs by default for normal threads) and, on a busy
//! machine, by however long the scheduler runs other threads first. A
//! 1 µs slack removes the first; `SCHED_FIFO` (root or `CAP_SYS_NICE`)
//! the second: a FIFO thread runs as soon as it is runnable, ahead of every
//! normal thread. The kernel's real-time throttling
//! (`/proc/sys/kernel/sched_rt_runtime_us`, 95 % by default) keeps a
//! runaway FIFO thread from locking up the machine.

/// What [`configure`] managed to set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RtStatus {
    /// The timer slack is 1 µs (`prctl(PR_SET_TIMERSLACK)` succeeded).
    pub low_slack: bool,
    /// The `SCHED_FIFO` priority the thread runs at, if it was asked for
    /// and granted.
    pub fifo_priority: Option<u8>,
}

/// Sets a 1 µs timer slack on the calling thread and, when `fifo` is
/// given, the `SCHED_FIFO` policy at that priority (1..=99). The slack is
/// best effort; a refused FIFO request is an error naming the reason
/// (usually: not root and no `CAP_SYS_NICE`).
pub fn configure(fifo: Option<u8>) -> Result<RtStatus, String> {
    // SAFETY: prctl with PR_SET_TIMERSLACK takes one integer argument and
    // changes only the calling thread's timer slack.
    let low_slack = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong) } == 0;
    let Some(priority) = fifo else {
        return Ok(RtStatus {
            low_slack,
            fifo_priority: None,
        });
    };
    if !(1..=99).contains(&priority) {
        return Err(format!("real-time priority {priority} is not in 1..=99"));
    }
    let param = libc::sched_param {
        sched_priority: priority as libc::c_int,
    };
    // SAFETY: a valid sched_param; pid 0 is the calling thread.
    let r = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if r != 0 {
        let e = std::io::Error::last_os_error();
        return Err(format!(
            "SCHED_FIFO priority {priority} refused: {e} (needs root or CAP_SYS_NICE)"
        ));
    }
    Ok(RtStatus {
        low_slack,
        fifo_priority: Some(priority),
    })
}

/// The simulated clock of `host sim` and `host run`: simulated time =
/// `scale` x the wall time since `epoch`. With `scale` < 1 (`--time-scale`)
/// both processes run the same physics and protocol slower than real time,
/// for machines (emulators) that cannot keep up; both sides of a bus must
/// use the same scale. Every clock read of the two loops goes through one
/// of these, so nothing is scaled twice or forgotten.
#[derive(Debug, Clone, Copy)]
pub struct SimClock {
    epoch: std::time::Instant,
    scale: f64,
}

impl SimClock {
    /// A clock at simulated time 0 now, running at `scale` (0 < scale <= 1).
    pub fn start(scale: f64) -> std::result::Result<SimClock, String> {
        check_time_scale(scale)?;
        Ok(SimClock {
            epoch: std::time::Instant::now(),
            scale,
        })
    }

    /// Simulated seconds per wall second.
    pub fn scale(&self) -> f64 {
        self.scale
    }

    /// Simulated time at the wall instant `at` (s; 0 before the epoch).
    pub fn at(&self, at: std::time::Instant) -> f64 {
        at.saturating_duration_since(self.epoch).as_secs_f64() * self.scale
    }

    /// Simulated time now (s).
    pub fn now_s(&self) -> f64 {
        self.at(std::time::Instant::now())
    }

    /// Simulated time now (µs), for the protocol state machines.
    pub fn now_us(&self) -> u64 {
        (self.now_s() * 1e6) as u64
    }

    /// The wall time a simulated span `sim_s` (s, >= 0) takes.
    pub fn wall(&self, sim_s: f64) -> std::time::Duration {
        std::time::Duration::from_secs_f64((sim_s / self.scale).max(0.0))
    }

    /// The wall instant at which the simulated time is `sim_s` (s).
    pub fn instant_of(&self, sim_s: f64) -> std::time::Instant {
        self.epoch + self.wall(sim_s)
    }

    /// Wall time since the epoch (s).
    pub fn wall_elapsed_s(&self) -> f64 {
        self.epoch.elapsed().as_secs_f64()
    }
}

/// Checks a time scale: a number in (0, 1].
pub fn check_time_scale(scale: f64) -> std::result::Result<(), String> {
    if scale.is_finite() && scale > 0.0 && scale <= 1.0 {
        Ok(())
    } else {
        Err(format!("time scale {scale} is not a number in (0, 1]"))
    }
}
