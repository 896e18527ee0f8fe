//! The in-process virtual bus: every frame sent by one endpoint reaches
//! every other endpoint (and the sender too when it asked for its own
//! frames), through the receivers' acceptance filters, in send order.
//!
//! Error conditions can be injected ([`VirtualBus::inject`]) so that the
//! bus-off handling can be tested without hardware; an endpoint that was
//! put bus-off refuses to send until [`VirtualBus::restart`].

use crate::{now, BusCondition, BusError, Filter, Received, TimedFrame, Transport};
use shoulder_canopen::CanFrame;
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, Sender};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;

struct Port {
    id: usize,
    tx: Sender<Received>,
    filters: Vec<Filter>,
    receive_own: bool,
    bus_off: bool,
}

#[derive(Default)]
struct Shared {
    ports: Vec<Port>,
    next_id: usize,
    frames: u64,
    /// Stamps frames in simulated time when set (lockstep); else the wall
    /// clock.
    clock: Option<crate::clock::SimClock>,
}

impl Shared {
    fn time(&self) -> Duration {
        match &self.clock {
            Some(c) => Duration::from_secs_f64(c.now_s().max(0.0)),
            None => now(),
        }
    }
}

/// A virtual bus; clone it to hand it to other threads.
#[derive(Clone, Default)]
pub struct VirtualBus {
    shared: Arc<Mutex<Shared>>,
}

/// One endpoint of a [`VirtualBus`].
pub struct VirtualEndpoint {
    id: usize,
    bus: VirtualBus,
    rx: Receiver<Received>,
    name: String,
}

impl VirtualBus {
    /// An empty bus.
    pub fn new() -> Self {
        Self::default()
    }

    fn lock(&self) -> MutexGuard<'_, Shared> {
        // A panicking holder cannot leave the port list inconsistent.
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A new endpoint (a node's controller on the bus).
    pub fn endpoint(&self) -> VirtualEndpoint {
        let (tx, rx) = mpsc::channel();
        let mut s = self.lock();
        let id = s.next_id;
        s.next_id += 1;
        s.ports.push(Port {
            id,
            tx,
            filters: Vec::new(),
            receive_own: false,
            bus_off: false,
        });
        VirtualEndpoint {
            id,
            bus: self.clone(),
            rx,
            name: super::VIRTUAL.to_string(),
        }
    }

    /// Stamps every frame and error frame from now on with `clock`'s
    /// simulated time instead of the wall clock, so that a capture of a
    /// lockstep run is the same file every run.
    pub fn stamp_with(&self, clock: crate::clock::SimClock) {
        self.lock().clock = Some(clock);
    }

    /// Delivers an error frame with `condition` to every endpoint; bus-off
    /// also stops every endpoint from sending.
    pub fn inject(&self, condition: BusCondition) {
        let mut s = self.lock();
        let t = s.time();
        for p in &mut s.ports {
            if condition == BusCondition::BusOff {
                p.bus_off = true;
            }
            let _ = p.tx.send(Received::Error(t, condition));
        }
    }

    /// Ends bus-off on every endpoint (reports [`BusCondition::Restarted`]).
    pub fn restart(&self) {
        let mut s = self.lock();
        let t = s.time();
        for p in &mut s.ports {
            p.bus_off = false;
            let _ = p.tx.send(Received::Error(t, BusCondition::Restarted));
        }
    }

    /// Frames sent on this bus so far.
    pub fn frames_sent(&self) -> u64 {
        self.lock().frames
    }
}

impl Drop for VirtualEndpoint {
    fn drop(&mut self) {
        let id = self.id;
        self.bus.lock().ports.retain(|p| p.id != id);
    }
}

impl Transport for VirtualEndpoint {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let mut s = self.bus.lock();
        let t = s.time();
        if s.ports.iter().any(|p| p.id == self.id && p.bus_off) {
            return Err(BusError::BusOff {
                iface: self.name.clone(),
            });
        }
        s.frames += 1;
        let id = frame.raw_id();
        for p in &s.ports {
            if (p.id != self.id || p.receive_own)
                && (p.filters.is_empty() || p.filters.iter().any(|f| f.accepts(id)))
            {
                // A dropped receiver is an endpoint going away: not an error.
                let _ = p.tx.send(Received::Frame(TimedFrame {
                    time: t,
                    frame: *frame,
                }));
            }
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, BusError> {
        match self.rx.recv_timeout(timeout) {
            Ok(r) => Ok(Some(r)),
            Err(RecvTimeoutError::Timeout) => Ok(None),
            Err(RecvTimeoutError::Disconnected) => Err(BusError::Closed),
        }
    }

    fn set_filters(&mut self, filters: &[Filter]) -> Result<(), BusError> {
        let id = self.id;
        if let Some(p) = self.bus.lock().ports.iter_mut().find(|p| p.id == id) {
            p.filters = filters.to_vec();
        }
        Ok(())
    }

    fn set_receive_own(&mut self, on: bool) -> Result<(), BusError> {
        let id = self.id;
        if let Some(p) = self.bus.lock().ports.iter_mut().find(|p| p.id == id) {
            p.receive_own = on;
        }
        Ok(())
    }

    fn name(&self) -> &str {
        &self.name
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(id: u16, d: &[u8]) -> CanFrame {
        CanFrame::standard(id, d).unwrap()
    }

    fn got(e: &mut VirtualEndpoint) -> Option<CanFrame> {
        match e.recv(Duration::from_millis(20)).unwrap() {
            Some(Received::Frame(t)) => Some(t.frame),
            Some(Received::Error(..)) => panic!("error frame"),
            None => None,
        }
    }

    #[test]
    fn broadcast_to_others_not_to_self_unless_asked() {
        let bus = VirtualBus::new();
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        let mut c = bus.endpoint();
        a.send(&frame(0x123, &[1, 2])).unwrap();
        assert_eq!(got(&mut b), Some(frame(0x123, &[1, 2])));
        assert_eq!(got(&mut c), Some(frame(0x123, &[1, 2])));
        assert_eq!(got(&mut a), None);
        a.set_receive_own(true).unwrap();
        a.send(&frame(0x7, &[])).unwrap();
        assert_eq!(got(&mut a), Some(frame(0x7, &[])));
        assert_eq!(bus.frames_sent(), 2);
    }

    #[test]
    fn order_is_kept_and_filters_apply() {
        let bus = VirtualBus::new();
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        b.set_filters(&[Filter {
            id: 0x180,
            mask: 0x780,
        }])
        .unwrap();
        for i in 0..100u8 {
            a.send(&frame(0x180 + (i % 8) as u16, &[i])).unwrap();
            a.send(&frame(0x700, &[i])).unwrap();
        }
        for i in 0..100u8 {
            assert_eq!(got(&mut b), Some(frame(0x180 + (i % 8) as u16, &[i])));
        }
        assert_eq!(got(&mut b), None);
    }

    #[test]
    fn bus_off_is_visible_and_blocks_sending_until_restart() {
        let bus = VirtualBus::new();
        let mut a = bus.endpoint();
        let mut b = bus.endpoint();
        bus.inject(BusCondition::BusOff);
        assert!(matches!(
            a.recv(Duration::from_millis(10)).unwrap(),
            Some(Received::Error(_, BusCondition::BusOff))
        ));
        assert!(matches!(
            a.send(&frame(1, &[])),
            Err(BusError::BusOff { .. })
        ));
        bus.restart();
        a.send(&frame(1, &[])).unwrap();
        assert!(matches!(
            b.recv(Duration::from_millis(10)).unwrap(),
            Some(Received::Error(_, BusCondition::BusOff))
        ));
    }

    #[test]
    fn works_across_threads() {
        let bus = VirtualBus::new();
        let mut rx = bus.endpoint();
        let mut tx = bus.endpoint();
        let h = std::thread::spawn(move || {
            for i in 0..1000u16 {
                tx.send(&frame(i & 0x7FF, &i.to_le_bytes())).unwrap();
            }
        });
        for i in 0..1000u16 {
            let f = got(&mut rx).unwrap();
            assert_eq!(f.raw_id(), (i & 0x7FF) as u32);
        }
        h.join().unwrap();
    }
}
