//! SocketCAN (Linux) through the `socketcan` crate: classic frames, error
//! frames enabled, read timeouts, kernel acceptance filters, bus-off
//! visible (as a received [`BusCondition::BusOff`] and as
//! [`BusError::BusOff`] on send until the controller restarts).
//!
//! The socket is non-blocking; a receive with a timeout waits in `ppoll(2)`
//! (nanosecond timeout, high-resolution timer), not with `SO_RCVTIMEO`,
//! which the kernel rounds up to whole jiffies (4 ms at Debian's HZ=250):
//! a real-time loop that waits 200 µs for a frame would sleep 4 ms, and a
//! zero timeout would mean "block forever". `recv(Duration::ZERO)` returns
//! at once.
//!
//! A kernel without CAN support (no `AF_CAN`, as on this project's build
//! machine and CI) fails at [`SocketCanBus::open`] with a clear error.

use crate::{BusCondition, BusError, Filter, Received, TimedFrame, Transport};
use shoulder_canopen::CanFrame;
use socketcan::errors::ControllerProblem;
use socketcan::{CanError, CanFilter, CanSocket, Socket, SocketOptions};
use std::io::ErrorKind;
use std::os::fd::AsRawFd;
use std::time::{Duration, Instant, UNIX_EPOCH};

/// An open SocketCAN raw socket.
pub struct SocketCanBus {
    socket: CanSocket,
    iface: String,
    bus_off: bool,
}

/// How long `send` retries a full TX queue before it reports the error.
const WRITE_TIMEOUT: Duration = Duration::from_millis(100);

/// Why opening `iface` failed, in words: `EAFNOSUPPORT` ("address family
/// not supported") or `ENODEV` ("no such device") on a kernel without
/// `/proc/net/can` means no SocketCAN at all; `ENODEV` otherwise a missing
/// interface.
fn open_error(iface: &str, e: &std::io::Error) -> BusError {
    let no_can = !std::path::Path::new("/proc/net/can").exists();
    let reason = match e.raw_os_error() {
        Some(libc::EAFNOSUPPORT | libc::ENODEV) if no_can => "this kernel has no SocketCAN (AF_CAN not supported); load the \
                              can, can_raw and vcan modules, or run inside the project's VM \
                              (docs/can.md), or use --iface virtual"
            .to_string(),
        Some(libc::ENODEV) => format!("no such interface ({e}); create it with `ip link add dev {iface} type vcan && ip link set up {iface}`"),
        _ => e.to_string(),
    };
    BusError::Open {
        iface: iface.to_string(),
        reason,
    }
}

impl SocketCanBus {
    /// Opens `iface` with error frames enabled, non-blocking, and a 100 ms
    /// write timeout.
    pub fn open(iface: &str) -> Result<Self, BusError> {
        let socket = CanSocket::open(iface).map_err(|e| open_error(iface, &e))?;
        let io = |source| BusError::Io {
            iface: iface.to_string(),
            source,
        };
        socket.set_error_filter_accept_all().map_err(io)?;
        // `read_frame_with_timestamp` needs the kernel's SCM_TIMESTAMPNS
        // (socketcan 3.6 reads it with recvmsg; without the option every
        // receive fails with "no SO_TIMESTAMPNS control message received").
        // Found by the VM test of sim + run; verified in the VM with
        // `host monitor` decoding frames sent by cansend.
        socket.set_recv_timestamp(true).map_err(io)?;
        socket.set_nonblocking(true).map_err(io)?;
        Ok(SocketCanBus {
            socket,
            iface: iface.to_string(),
            bus_off: false,
        })
    }

    fn io(&self, source: std::io::Error) -> BusError {
        BusError::Io {
            iface: self.iface.clone(),
            source,
        }
    }

    /// Waits until the socket is readable or `timeout` passed (either is
    /// fine: the caller reads and looks at the clock); an interrupted wait
    /// returns early.
    fn wait_readable(&self, timeout: Duration) -> Result<(), BusError> {
        let mut fd = libc::pollfd {
            fd: self.socket.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let ts = libc::timespec {
            tv_sec: timeout.as_secs().min(i32::MAX as u64) as libc::time_t,
            tv_nsec: timeout.subsec_nanos() as libc::c_long,
        };
        // SAFETY: one valid pollfd for the socket this struct owns, a valid
        // timespec, no signal mask; ppoll writes only `fd.revents`.
        let r = unsafe { libc::ppoll(&mut fd, 1, &ts, std::ptr::null()) };
        if r < 0 {
            let e = std::io::Error::last_os_error();
            if e.kind() != ErrorKind::Interrupted {
                return Err(self.io(e));
            }
        }
        Ok(())
    }
}

/// The condition an error frame reports.
fn condition(err: CanError, bits: u32) -> BusCondition {
    match err {
        CanError::BusOff => BusCondition::BusOff,
        CanError::Restarted => BusCondition::Restarted,
        CanError::ControllerProblem(p) => {
            match p {
                ControllerProblem::ReceiveErrorPassive
                | ControllerProblem::TransmitErrorPassive => BusCondition::Passive,
                ControllerProblem::ReceiveErrorWarning
                | ControllerProblem::TransmitErrorWarning => BusCondition::Warning,
                ControllerProblem::Active => BusCondition::Active,
                _ => BusCondition::Other(bits),
            }
        }
        _ => BusCondition::Other(bits),
    }
}

impl Transport for SocketCanBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if self.bus_off {
            return Err(BusError::BusOff {
                iface: self.iface.clone(),
            });
        }
        let Some(f) = frame.to_frame::<socketcan::CanFrame>() else {
            return Err(self.io(std::io::Error::new(
                ErrorKind::InvalidInput,
                "frame not representable",
            )));
        };
        // A full TX queue answers ENOBUFS (or EAGAIN: the socket is
        // non-blocking) at once: retry for up to WRITE_TIMEOUT. ENETDOWN
        // ("network is down"): the interface is down or bus-off.
        let start = Instant::now();
        loop {
            match self.socket.write_frame(&f) {
                Ok(()) => return Ok(()),
                Err(e)
                    if (e.raw_os_error() == Some(libc::ENOBUFS)
                        || e.kind() == ErrorKind::WouldBlock)
                        && start.elapsed() < WRITE_TIMEOUT =>
                {
                    std::thread::sleep(Duration::from_micros(100));
                }
                Err(e) if e.raw_os_error() == Some(libc::ENETDOWN) => {
                    return Err(BusError::BusOff {
                        iface: self.iface.clone(),
                    })
                }
                Err(e) => return Err(self.io(e)),
            }
        }
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, BusError> {
        let deadline = Instant::now() + timeout;
        let (frame, t) = loop {
            match self.socket.read_frame_with_timestamp() {
                Ok(x) => break x,
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    let left = deadline.saturating_duration_since(Instant::now());
                    if left.is_zero() {
                        return Ok(None);
                    }
                    self.wait_readable(left)?;
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io(e)),
            }
        };
        let time = t.duration_since(UNIX_EPOCH).unwrap_or_default();
        Ok(Some(match frame {
            socketcan::CanFrame::Error(ef) => {
                let bits = ef.error_bits();
                let c = condition(ef.into_error(), bits);
                match c {
                    BusCondition::BusOff => self.bus_off = true,
                    BusCondition::Restarted | BusCondition::Active => self.bus_off = false,
                    _ => {}
                }
                Received::Error(time, c)
            }
            other => Received::Frame(TimedFrame {
                time,
                frame: CanFrame::from_frame(&other),
            }),
        }))
    }

    fn set_filters(&mut self, filters: &[Filter]) -> Result<(), BusError> {
        let r = if filters.is_empty() {
            self.socket.set_filter_accept_all()
        } else {
            let f: Vec<CanFilter> = filters
                .iter()
                .map(|f| CanFilter::new(f.id, f.mask))
                .collect();
            self.socket.set_filters(&f)
        };
        r.map_err(|e| self.io(e))
    }

    fn set_receive_own(&mut self, on: bool) -> Result<(), BusError> {
        self.socket.set_recv_own_msgs(on).map_err(|e| self.io(e))
    }

    fn name(&self) -> &str {
        &self.iface
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a kernel without AF_CAN (this machine, CI) opening fails with a
    /// message that says so; with CAN (the VM) a missing interface is named.
    #[test]
    fn open_fails_clearly_without_can() {
        match SocketCanBus::open("shoulder-none0") {
            Ok(_) => panic!("interface shoulder-none0 should not exist"),
            Err(e) => {
                let msg = e.to_string();
                assert!(msg.contains("shoulder-none0"), "{msg}");
                assert!(
                    msg.contains("AF_CAN")
                        || msg.contains("no such interface")
                        || msg.contains("No such device"),
                    "{msg}"
                );
            }
        }
    }
}
