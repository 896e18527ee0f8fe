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
use socketcan::errors::ControllerProblems;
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
        // (socketcan reads it with recvmsg, since 3.6; without the option every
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
///
/// One error frame can report several conditions at once (socketcan 4
/// decodes every class bit of the frame into its own
/// [`ErrorCause`](socketcan::errors::ErrorCause)): the
/// most consequential one is reported, in the order bus-off, restarted,
/// error passive, error warning, back to error active; anything else is
/// [`BusCondition::Other`] with the frame's error class bits.
fn condition(err: &CanError, bits: u32) -> BusCondition {
    if err.is_bus_off() {
        return BusCondition::BusOff;
    }
    if err.is_restarted() {
        return BusCondition::Restarted;
    }
    let problems = err.controller().unwrap_or(ControllerProblems::empty());
    if problems.intersects(ControllerProblems::RX_PASSIVE | ControllerProblems::TX_PASSIVE) {
        BusCondition::Passive
    } else if problems.intersects(ControllerProblems::RX_WARNING | ControllerProblems::TX_WARNING) {
        BusCondition::Warning
    } else if problems.contains(ControllerProblems::ACTIVE) {
        BusCondition::Active
    } else {
        BusCondition::Other(bits)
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
                let c = condition(&ef.into_error(), bits);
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
    use socketcan::CanErrorFrame;

    /// The condition of an error frame with class bits `class` and data
    /// `data`, decoded as `recv` decodes it.
    fn decode(class: u32, data: &[u8]) -> BusCondition {
        let ef = CanErrorFrame::new_error(class, data).unwrap();
        let bits = ef.error_bits();
        condition(&ef.into_error(), bits)
    }

    #[test]
    fn error_frames_map_to_the_bus_condition() {
        let crtl = |b: libc::c_int| [0, b as u8];
        assert_eq!(decode(libc::CAN_ERR_BUSOFF, &[]), BusCondition::BusOff);
        assert_eq!(
            decode(libc::CAN_ERR_RESTARTED, &[]),
            BusCondition::Restarted
        );
        for (b, want) in [
            (libc::CAN_ERR_CRTL_RX_PASSIVE, BusCondition::Passive),
            (libc::CAN_ERR_CRTL_TX_PASSIVE, BusCondition::Passive),
            (libc::CAN_ERR_CRTL_RX_WARNING, BusCondition::Warning),
            (libc::CAN_ERR_CRTL_TX_WARNING, BusCondition::Warning),
            (libc::CAN_ERR_CRTL_ACTIVE, BusCondition::Active),
            (
                libc::CAN_ERR_CRTL_RX_OVERFLOW,
                BusCondition::Other(libc::CAN_ERR_CRTL),
            ),
        ] {
            assert_eq!(
                decode(libc::CAN_ERR_CRTL, &crtl(b)),
                want,
                "data[1] {b:#04x}"
            );
        }
        // A symmetric transition: the kernel ORs the RX and TX states.
        let both = libc::CAN_ERR_CRTL_RX_WARNING | libc::CAN_ERR_CRTL_TX_WARNING;
        assert_eq!(
            decode(libc::CAN_ERR_CRTL, &crtl(both)),
            BusCondition::Warning
        );
        // Several classes in one frame (state change with error counters,
        // bus-off with counters): the most consequential condition.
        let cnt = [0, libc::CAN_ERR_CRTL_TX_PASSIVE as u8, 0, 0, 0, 0, 130, 0];
        assert_eq!(
            decode(libc::CAN_ERR_CRTL | libc::CAN_ERR_CNT, &cnt),
            BusCondition::Passive
        );
        let off = [0, 0, 0, 0, 0, 0, 255, 0];
        assert_eq!(
            decode(libc::CAN_ERR_BUSOFF | libc::CAN_ERR_CNT, &off),
            BusCondition::BusOff
        );
        // Anything else keeps its class bits.
        assert_eq!(
            decode(libc::CAN_ERR_ACK, &[]),
            BusCondition::Other(libc::CAN_ERR_ACK)
        );
    }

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
