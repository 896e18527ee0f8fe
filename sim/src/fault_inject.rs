//! Fault injection for the reliability campaign (issue 7): a [`Transport`]
//! wrapper ([`FaultyTransport`], over the virtual bus or SocketCAN alike)
//! that drops, delays, duplicates, corrupts, reorders frames, kills a node,
//! floods the bus, injects frames or bus conditions; and a [`Legs`] wrapper
//! ([`FaultyLegs`]) for sensor faults (stuck, noise burst, NaN, out of range,
//! an offset that makes the four lengths inconsistent).
//!
//! Faults are data ([`FaultSpec`]): what, in which direction, from which
//! cycle to which. The cycle is counted from the SYNC frames the wrapper
//! sees (sent on the master's side, received on the drives' side), so cycle
//! `k` is the one started by the `k`-th SYNC, the same numbering as
//! [`shoulder_canopen::master::MasterStats::syncs`]. Random choices
//! (bit flips, noise) come from a seeded generator: a scenario is
//! deterministic up to the real-time scheduling of the threads, and fully
//! deterministic in lockstep (`crate::lockstep`, the wrapper's delays then
//! in simulated time: [`FaultyTransport::with_clock`]).

use crate::drives::Legs;
use embedded_can::Frame;
use shoulder_bus::clock::SimClock;
use shoulder_bus::{BusCondition, BusError, Filter, Received, TimedFrame, Transport};
use shoulder_canopen::cob_id::{self, CobId};
use shoulder_canopen::CanFrame;
use shoulder_core::noise::NoiseRng;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

/// Which frames a fault applies to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Match {
    /// Every frame.
    Any,
    /// One identifier.
    Id(u32),
    /// Every frame a drive sends (EMCY, feedback, SDO response, heartbeat
    /// of node `n`).
    Node(u8),
}

impl Match {
    fn matches(&self, f: &CanFrame) -> bool {
        let id = f.raw_id();
        match *self {
            Match::Any => true,
            Match::Id(i) => id == i,
            Match::Node(n) => matches!(
                shoulder_canopen::standard_id(f).and_then(CobId::classify),
                Ok(CobId::Emcy(x) | CobId::Feedback(x) | CobId::SdoResponse(x) | CobId::Heartbeat(x))
                    if x.get() == n
            ),
        }
    }
}

/// How a frame is corrupted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Corruption {
    /// One byte shorter (a wrong length: malformed).
    Truncate,
    /// `bits` random bit flips in the data (a plausible but wrong value, or
    /// an out-of-range one).
    FlipBits(u8),
    /// The 16-bit field at byte `offset` set to `0x7FFF` (beyond every
    /// force signal's range).
    OutOfRange(u8),
    /// The identifier replaced (an unknown or foreign id).
    Id(u16),
    /// The 16-bit little-endian field at byte `offset` set to `value` (a
    /// setpoint replaced: a drive that does not get what the master sends).
    Set16 {
        /// Byte offset.
        offset: u8,
        /// The value.
        value: i16,
    },
    /// The feedback's status nibble (bits 28..31) set to these flags (a
    /// drive reporting FAULT or HOLD).
    Status(u8),
}

/// What a fault does.
#[derive(Debug, Clone, PartialEq)]
pub enum FaultAction {
    /// Drops every `every`-th matching frame (1: all of them).
    Drop {
        /// Frames.
        frames: Match,
        /// 1 = every frame.
        every: u32,
    },
    /// Delivers matching frames late.
    Delay {
        /// Frames.
        frames: Match,
        /// By how long.
        by: Duration,
    },
    /// Delivers every matching frame twice.
    Duplicate {
        /// Frames.
        frames: Match,
    },
    /// Corrupts matching frames.
    Corrupt {
        /// Frames.
        frames: Match,
        /// How.
        how: Corruption,
    },
    /// Swaps each matching frame with the next matching one.
    Reorder {
        /// Frames.
        frames: Match,
    },
    /// A second sender: right after each matching frame, `frame` too (on
    /// the master's Tx side, after each setpoint frame: another controller
    /// whose setpoints the drives apply for the rest of the cycle, and which
    /// the master does not hear).
    After {
        /// Frames.
        frames: Match,
        /// The frame that follows each of them.
        frame: CanFrame,
    },
    /// A dead node: none of its frames passes.
    Kill {
        /// Node id.
        node: u8,
    },
    /// `per_cycle` copies of `frame` on every SYNC (a babbling node, or a
    /// stream of malformed/EMCY frames).
    Inject {
        /// The frame.
        frame: CanFrame,
        /// Copies per cycle.
        per_cycle: u32,
    },
    /// An error frame reporting `condition`, once, at the start.
    Condition {
        /// The condition.
        condition: BusCondition,
    },
    /// The controller goes bus-off: an error frame, then every send fails.
    BusOff,
}

/// Which way a fault acts on the wrapped endpoint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// On frames this endpoint receives.
    Rx,
    /// On frames this endpoint sends.
    Tx,
}

/// One fault: what, which way, when (cycles, inclusive start, exclusive
/// end).
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    /// Which way.
    pub direction: Direction,
    /// First cycle.
    pub start: u64,
    /// First cycle without the fault (`None`: to the end).
    pub end: Option<u64>,
    /// What.
    pub action: FaultAction,
}

impl FaultSpec {
    fn active(&self, cycle: u64) -> bool {
        cycle >= self.start && !matches!(self.end, Some(e) if cycle >= e)
    }
}

/// What the wrapper did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InjectStats {
    /// Frames dropped.
    pub dropped: u64,
    /// Frames delayed.
    pub delayed: u64,
    /// Extra copies delivered.
    pub duplicated: u64,
    /// Frames corrupted.
    pub corrupted: u64,
    /// Frames reordered.
    pub reordered: u64,
    /// Frames injected.
    pub injected: u64,
    /// Error frames injected.
    pub conditions: u64,
}

/// A shared cycle counter (SYNCs seen).
pub type CycleCounter = Arc<AtomicU64>;

/// The fault-injecting transport.
pub struct FaultyTransport<T: Transport> {
    inner: T,
    specs: Vec<FaultSpec>,
    cycle: CycleCounter,
    rng: NoiseRng,
    /// The clock of the delays (real time unless [`FaultyTransport::with_clock`]).
    clock: SimClock,
    /// Frames to receive at a time (s, simulated; delayed, duplicated, injected).
    rx_queue: VecDeque<(f64, Received)>,
    /// Frames to send at a time (s, simulated; delayed on the way out).
    tx_queue: VecDeque<(f64, CanFrame)>,
    held: [Option<CanFrame>; 2],
    counts: Vec<u64>,
    fired: Vec<bool>,
    bus_off: bool,
    stats: InjectStats,
}

fn dir_index(d: Direction) -> usize {
    match d {
        Direction::Rx => 0,
        Direction::Tx => 1,
    }
}

fn is_sync(f: &CanFrame) -> bool {
    f.raw_id() == u32::from(cob_id::SYNC) && f.dlc() <= 1
}

impl<T: Transport> FaultyTransport<T> {
    /// Wraps `inner` with `specs`; `seed` drives every random choice.
    pub fn new(inner: T, specs: Vec<FaultSpec>, seed: u64) -> Self {
        let n = specs.len();
        FaultyTransport {
            inner,
            specs,
            cycle: Arc::new(AtomicU64::new(0)),
            rng: NoiseRng::new(seed),
            clock: SimClock::real_time(),
            rx_queue: VecDeque::new(),
            tx_queue: VecDeque::new(),
            held: [None, None],
            counts: vec![0; n],
            fired: vec![false; n],
            bus_off: false,
            stats: InjectStats::default(),
        }
    }

    /// Delays measured on `clock` (a lockstep run's: the delays are then
    /// simulated time; the timeouts given to [`Transport::recv`] are wall
    /// time at the clock's scale, as everywhere).
    pub fn with_clock(mut self, clock: SimClock) -> Self {
        self.clock = clock;
        self
    }

    /// The cycle counter (SYNCs seen so far), to share with a
    /// [`FaultyLegs`] or a test.
    pub fn cycle_counter(&self) -> CycleCounter {
        self.cycle.clone()
    }

    /// What was injected so far.
    pub fn stats(&self) -> InjectStats {
        self.stats
    }

    /// The wrapped transport.
    pub fn into_inner(self) -> T {
        self.inner
    }

    fn cycle(&self) -> u64 {
        self.cycle.load(Ordering::Relaxed)
    }

    fn corrupt(&mut self, f: &CanFrame, how: Corruption) -> CanFrame {
        let d = f.data();
        let id = f.raw_id() as u16;
        let out = match how {
            Corruption::Truncate => {
                let n = d.len().saturating_sub(1);
                CanFrame::standard(id, &d[..n])
            }
            Corruption::FlipBits(bits) => {
                let mut v = d.to_vec();
                if !v.is_empty() {
                    for _ in 0..bits {
                        let b = self.rng.next_u32() as usize % (v.len() * 8);
                        v[b / 8] ^= 1 << (b % 8);
                    }
                }
                CanFrame::standard(id, &v)
            }
            Corruption::OutOfRange(offset) => {
                let mut v = d.to_vec();
                let o = offset as usize;
                if o + 1 < v.len() {
                    v[o..o + 2].copy_from_slice(&0x7FFFi16.to_le_bytes());
                }
                CanFrame::standard(id, &v)
            }
            Corruption::Id(new) => CanFrame::standard(new, d),
            Corruption::Set16 { offset, value } => {
                let mut v = d.to_vec();
                let o = offset as usize;
                if o + 1 < v.len() {
                    v[o..o + 2].copy_from_slice(&value.to_le_bytes());
                }
                CanFrame::standard(id, &v)
            }
            Corruption::Status(flags) => {
                let mut v = d.to_vec();
                if let Some(b) = v.get_mut(3) {
                    *b = (*b & 0x0F) | ((flags & 0x0F) << 4);
                }
                CanFrame::standard(id, &v)
            }
        };
        self.stats.corrupted += 1;
        out.unwrap_or(*f)
    }

    /// The frames (with their extra delay) that `frame` becomes.
    fn transform(&mut self, dir: Direction, frame: CanFrame) -> Vec<(Duration, CanFrame)> {
        let cycle = self.cycle();
        let mut out = vec![(Duration::ZERO, frame)];
        for i in 0..self.specs.len() {
            if self.specs[i].direction != dir || !self.specs[i].active(cycle) {
                continue;
            }
            let action = self.specs[i].action.clone();
            let mut next = Vec::with_capacity(out.len());
            for (delay, f) in out {
                match &action {
                    FaultAction::Drop { frames, every } if frames.matches(&f) => {
                        self.counts[i] += 1;
                        if self.counts[i].is_multiple_of((*every).max(1) as u64) {
                            self.stats.dropped += 1;
                        } else {
                            next.push((delay, f));
                        }
                    }
                    FaultAction::After { frames, frame } if frames.matches(&f) => {
                        self.stats.injected += 1;
                        next.push((delay, f));
                        next.push((delay, *frame));
                    }
                    FaultAction::Kill { node } if Match::Node(*node).matches(&f) => {
                        self.stats.dropped += 1;
                    }
                    FaultAction::Delay { frames, by } if frames.matches(&f) => {
                        self.stats.delayed += 1;
                        next.push((delay + *by, f));
                    }
                    FaultAction::Duplicate { frames } if frames.matches(&f) => {
                        self.stats.duplicated += 1;
                        next.push((delay, f));
                        next.push((delay, f));
                    }
                    FaultAction::Corrupt { frames, how } if frames.matches(&f) => {
                        let g = self.corrupt(&f, *how);
                        next.push((delay, g));
                    }
                    FaultAction::Reorder { frames } if frames.matches(&f) => {
                        let slot = &mut self.held[dir_index(dir)];
                        match slot.take() {
                            None => *slot = Some(f),
                            Some(h) => {
                                self.stats.reordered += 2;
                                next.push((delay, f));
                                next.push((delay, h));
                            }
                        }
                    }
                    _ => next.push((delay, f)),
                }
            }
            out = next;
        }
        out
    }

    /// Per-cycle injections after the `cycle`-th SYNC, and the one-shot
    /// conditions that are due: sends the Tx ones, returns the Rx ones.
    fn on_sync(&mut self) -> Result<Vec<Received>, BusError> {
        let cycle = self.cycle.fetch_add(1, Ordering::Relaxed) + 1;
        let mut rx = Vec::new();
        for i in 0..self.specs.len() {
            if !self.specs[i].active(cycle) {
                continue;
            }
            let dir = self.specs[i].direction;
            match self.specs[i].action.clone() {
                FaultAction::Inject { frame, per_cycle } => {
                    for _ in 0..per_cycle {
                        self.stats.injected += 1;
                        match dir {
                            Direction::Rx => rx.push(Received::Frame(TimedFrame {
                                time: shoulder_bus::now(),
                                frame,
                            })),
                            Direction::Tx => self.inner.send(&frame)?,
                        }
                    }
                }
                FaultAction::Condition { condition } if !self.fired[i] => {
                    self.fired[i] = true;
                    self.stats.conditions += 1;
                    rx.push(Received::Error(shoulder_bus::now(), condition));
                }
                FaultAction::BusOff if !self.fired[i] => {
                    self.fired[i] = true;
                    self.bus_off = true;
                    self.stats.conditions += 1;
                    rx.push(Received::Error(shoulder_bus::now(), BusCondition::BusOff));
                }
                _ => {}
            }
        }
        Ok(rx)
    }

    /// A wall-time span in the clock's simulated seconds.
    fn sim(&self, d: Duration) -> f64 {
        d.as_secs_f64() * self.clock.scale()
    }

    /// The time `t` (s, simulated) has come, as the clock's waits see it
    /// (a lockstep clock counts whole nanoseconds: comparing its time with
    /// a float could wait forever for a fraction of one).
    fn due(&self, t: f64) -> bool {
        self.clock.until(t).is_none()
    }

    fn flush_tx(&mut self) -> Result<(), BusError> {
        while self.tx_queue.front().is_some_and(|(t, _)| self.due(*t)) {
            if let Some((_, f)) = self.tx_queue.pop_front() {
                self.inner.send(&f)?;
            }
        }
        Ok(())
    }

    fn queue_rx(&mut self, frames: Vec<(Duration, CanFrame)>, time: Duration) {
        let items = frames
            .into_iter()
            .map(|(d, f)| (d, Received::Frame(TimedFrame { time, frame: f })))
            .collect();
        self.queue(items);
    }

    /// Queues received items, keeping the queue ordered by release time
    /// (and items of equal time in order).
    fn queue(&mut self, items: Vec<(Duration, Received)>) {
        let now = self.clock.now_s();
        for (d, r) in items {
            let at = now + self.sim(d);
            let pos = self
                .rx_queue
                .iter()
                .position(|(t, _)| *t > at)
                .unwrap_or(self.rx_queue.len());
            self.rx_queue.insert(pos, (at, r));
        }
    }
}

impl<T: Transport> Transport for FaultyTransport<T> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        if self.bus_off {
            return Err(BusError::BusOff {
                iface: self.inner.name().to_string(),
            });
        }
        self.flush_tx()?;
        let sync = is_sync(frame);
        if sync {
            // The cycle starts with this SYNC: its faults apply to it.
            self.inner.send(frame)?;
            let rx = self.on_sync()?;
            self.queue(rx.into_iter().map(|r| (Duration::ZERO, r)).collect());
            return Ok(());
        }
        let frames = self.transform(Direction::Tx, *frame);
        let now = self.clock.now_s();
        for (d, f) in frames {
            if d.is_zero() {
                self.inner.send(&f)?;
            } else {
                let at = now + self.sim(d);
                self.tx_queue.push_back((at, f));
            }
        }
        Ok(())
    }

    fn recv(&mut self, timeout: Duration) -> Result<Option<Received>, BusError> {
        let end = self.clock.now_s() + self.sim(timeout);
        loop {
            self.flush_tx()?;
            if self.rx_queue.front().is_some_and(|(t, _)| self.due(*t)) {
                return Ok(self.rx_queue.pop_front().map(|(_, r)| r));
            }
            let mut until = end;
            if let Some((t, _)) = self.rx_queue.front() {
                until = until.min(*t);
            }
            if let Some((t, _)) = self.tx_queue.front() {
                until = until.min(*t);
            }
            let wait = self.clock.until(until).unwrap_or(Duration::ZERO);
            match self.inner.recv(wait)? {
                Some(Received::Frame(tf)) => {
                    if is_sync(&tf.frame) {
                        // The injections of this cycle follow its SYNC.
                        let rx = self.on_sync()?;
                        let mut items = vec![(Duration::ZERO, Received::Frame(tf))];
                        items.extend(rx.into_iter().map(|r| (Duration::ZERO, r)));
                        self.queue(items);
                    } else {
                        let frames = self.transform(Direction::Rx, tf.frame);
                        self.queue_rx(frames, tf.time);
                    }
                }
                Some(other) => return Ok(Some(other)),
                None => {}
            }
            if self.due(end) && !self.rx_queue.front().is_some_and(|(t, _)| self.due(*t)) {
                return Ok(None);
            }
        }
    }

    fn set_filters(&mut self, filters: &[Filter]) -> Result<(), BusError> {
        self.inner.set_filters(filters)
    }

    fn set_receive_own(&mut self, on: bool) -> Result<(), BusError> {
        self.inner.set_receive_own(on)
    }

    fn name(&self) -> &str {
        self.inner.name()
    }
}

/// A sensor fault of one leg.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SensorFault {
    /// The LVDT reading freezes at its value when the fault starts.
    Stuck {
        /// Leg index 0..=3.
        leg: usize,
    },
    /// Gaussian noise of `sigma` (m) added to the LVDT reading.
    Noise {
        /// Leg index 0..=3.
        leg: usize,
        /// Standard deviation (m).
        sigma: f64,
    },
    /// The LVDT reads NaN.
    Nan {
        /// Leg index 0..=3.
        leg: usize,
    },
    /// The LVDT reads `value` (m), e.g. beyond any leg's length.
    OutOfRange {
        /// Leg index 0..=3.
        leg: usize,
        /// The reading (m).
        value: f64,
    },
    /// The LVDT reads `offset` (m) too long: the four lengths no longer
    /// describe one pose.
    Offset {
        /// Leg index 0..=3.
        leg: usize,
        /// Offset (m).
        offset: f64,
    },
}

/// Sensor faults on the plant, active from cycle `start` (of `cycle`, the
/// drives' side counter) to `end`.
pub struct FaultyLegs<L: Legs> {
    inner: L,
    fault: SensorFault,
    start: u64,
    end: Option<u64>,
    cycle: CycleCounter,
    rng: NoiseRng,
    stuck: Option<f64>,
}

impl<L: Legs> FaultyLegs<L> {
    /// `inner` with `fault` between cycles `start` and `end`.
    pub fn new(
        inner: L,
        fault: SensorFault,
        start: u64,
        end: Option<u64>,
        cycle: CycleCounter,
        seed: u64,
    ) -> Self {
        FaultyLegs {
            inner,
            fault,
            start,
            end,
            cycle,
            rng: NoiseRng::new(seed),
            stuck: None,
        }
    }

    /// The wrapped legs.
    pub fn inner(&self) -> &L {
        &self.inner
    }

    fn active(&self) -> bool {
        let c = self.cycle.load(Ordering::Relaxed);
        c >= self.start && !matches!(self.end, Some(e) if c >= e)
    }
}

impl<L: Legs> Legs for FaultyLegs<L> {
    fn advance_to(&mut self, t: f64, commands: &[f64; 4]) {
        self.inner.advance_to(t, commands);
    }

    fn sensors(&mut self) -> ([f64; 4], [f64; 4]) {
        let (mut l, f) = self.inner.sensors();
        if !self.active() {
            self.stuck = None;
            return (l, f);
        }
        match self.fault {
            SensorFault::Stuck { leg } => {
                if let Some(x) = l.get_mut(leg) {
                    *x = *self.stuck.get_or_insert(*x);
                }
            }
            SensorFault::Noise { leg, sigma } => {
                let n = self.rng.gaussian() * sigma;
                if let Some(x) = l.get_mut(leg) {
                    *x += n;
                }
            }
            SensorFault::Nan { leg } => {
                if let Some(x) = l.get_mut(leg) {
                    *x = f64::NAN;
                }
            }
            SensorFault::OutOfRange { leg, value } => {
                if let Some(x) = l.get_mut(leg) {
                    *x = value;
                }
            }
            SensorFault::Offset { leg, offset } => {
                if let Some(x) = l.get_mut(leg) {
                    *x += offset;
                }
            }
        }
        (l, f)
    }

    fn hold_forces(&self) -> Option<[f64; 4]> {
        self.inner.hold_forces()
    }

    fn healthy(&self) -> bool {
        self.inner.healthy()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shoulder_bus::virtual_bus::VirtualBus;
    use std::time::Instant;

    fn frame(id: u16, d: &[u8]) -> CanFrame {
        CanFrame::standard(id, d).unwrap()
    }

    fn recv_all(t: &mut dyn Transport) -> Vec<CanFrame> {
        let mut v = Vec::new();
        while let Ok(Some(r)) = t.recv(Duration::from_millis(20)) {
            if let Received::Frame(f) = r {
                v.push(f.frame);
            }
        }
        v
    }

    fn spec(direction: Direction, start: u64, action: FaultAction) -> FaultSpec {
        FaultSpec {
            direction,
            start,
            end: None,
            action,
        }
    }

    #[test]
    fn drop_duplicate_corrupt_and_kill_on_the_way_out() {
        let bus = VirtualBus::new();
        let mut rx = bus.endpoint();
        let specs = vec![
            spec(Direction::Tx, 1, FaultAction::Kill { node: 2 }),
            spec(
                Direction::Tx,
                1,
                FaultAction::Duplicate {
                    frames: Match::Id(0x183),
                },
            ),
            spec(
                Direction::Tx,
                1,
                FaultAction::Corrupt {
                    frames: Match::Id(0x181),
                    how: Corruption::Truncate,
                },
            ),
        ];
        let mut tx = FaultyTransport::new(bus.endpoint(), specs, 1);
        // Before the first SYNC nothing is touched.
        tx.send(&frame(0x182, &[1])).unwrap();
        tx.send(&frame(0x080, &[1])).unwrap();
        for id in [0x181, 0x182, 0x702, 0x183, 0x184] {
            tx.send(&frame(id, &[1, 2, 3])).unwrap();
        }
        let got: Vec<(u32, usize)> = recv_all(&mut rx)
            .iter()
            .map(|f| (f.raw_id(), f.data().len()))
            .collect();
        assert_eq!(
            got,
            vec![
                (0x182, 1),
                (0x080, 1),
                (0x181, 2),
                (0x183, 3),
                (0x183, 3),
                (0x184, 3)
            ]
        );
        assert_eq!(tx.cycle_counter().load(Ordering::Relaxed), 1);
        let s = tx.stats();
        assert_eq!((s.dropped, s.duplicated, s.corrupted), (2, 1, 1));
    }

    #[test]
    fn delay_reorder_inject_and_conditions_on_the_way_in() {
        let bus = VirtualBus::new();
        let mut tx = bus.endpoint();
        let specs = vec![
            spec(
                Direction::Rx,
                1,
                FaultAction::Delay {
                    frames: Match::Id(0x181),
                    by: Duration::from_millis(30),
                },
            ),
            spec(
                Direction::Rx,
                1,
                FaultAction::Reorder {
                    frames: Match::Id(0x700),
                },
            ),
            spec(
                Direction::Rx,
                1,
                FaultAction::Inject {
                    frame: frame(0x123, &[9]),
                    per_cycle: 2,
                },
            ),
            spec(
                Direction::Rx,
                1,
                FaultAction::Condition {
                    condition: BusCondition::Passive,
                },
            ),
        ];
        let mut rx = FaultyTransport::new(bus.endpoint(), specs, 1);
        tx.send(&frame(0x080, &[1])).unwrap();
        tx.send(&frame(0x181, &[1])).unwrap();
        tx.send(&frame(0x700, &[1])).unwrap();
        tx.send(&frame(0x700, &[2])).unwrap();
        tx.send(&frame(0x182, &[1])).unwrap();
        let mut got = Vec::new();
        let mut conditions = 0;
        let t0 = Instant::now();
        let mut delayed_at = None;
        while let Ok(Some(r)) = rx.recv(Duration::from_millis(60)) {
            match r {
                Received::Frame(f) => {
                    if f.frame.raw_id() == 0x181 {
                        delayed_at = Some(t0.elapsed());
                    }
                    got.push((f.frame.raw_id(), f.frame.data()[0]));
                }
                Received::Error(_, c) => {
                    assert_eq!(c, BusCondition::Passive);
                    conditions += 1;
                }
            }
        }
        assert_eq!(conditions, 1);
        assert_eq!(
            got,
            vec![
                (0x080, 1),
                (0x123, 9),
                (0x123, 9),
                (0x700, 2),
                (0x700, 1),
                (0x182, 1),
                (0x181, 1)
            ]
        );
        assert!(delayed_at.unwrap() >= Duration::from_millis(30));
    }

    #[test]
    fn bus_off_refuses_sends() {
        let bus = VirtualBus::new();
        let _other = bus.endpoint();
        let specs = vec![spec(Direction::Tx, 2, FaultAction::BusOff)];
        let mut t = FaultyTransport::new(bus.endpoint(), specs, 1);
        t.send(&frame(0x080, &[1])).unwrap();
        t.send(&frame(0x200, &[0; 8])).unwrap();
        t.send(&frame(0x080, &[2])).unwrap();
        assert!(matches!(
            t.send(&frame(0x200, &[0; 8])),
            Err(BusError::BusOff { .. })
        ));
        assert!(matches!(
            t.recv(Duration::from_millis(5)).unwrap(),
            Some(Received::Error(_, BusCondition::BusOff))
        ));
    }

    struct Fixed;
    impl Legs for Fixed {
        fn advance_to(&mut self, _t: f64, _c: &[f64; 4]) {}
        fn sensors(&mut self) -> ([f64; 4], [f64; 4]) {
            ([0.28, 0.29, 0.30, 0.31], [1.0; 4])
        }
    }

    #[test]
    fn sensor_faults_apply_in_their_window_only() {
        let c: CycleCounter = Arc::new(AtomicU64::new(0));
        let mut l = FaultyLegs::new(
            Fixed,
            SensorFault::Offset {
                leg: 2,
                offset: 0.005,
            },
            5,
            Some(7),
            c.clone(),
            3,
        );
        assert_eq!(l.sensors().0[2], 0.30);
        c.store(5, Ordering::Relaxed);
        assert!((l.sensors().0[2] - 0.305).abs() < 1e-12);
        c.store(7, Ordering::Relaxed);
        assert_eq!(l.sensors().0[2], 0.30);
        let mut n = FaultyLegs::new(Fixed, SensorFault::Nan { leg: 0 }, 0, None, c.clone(), 3);
        assert!(n.sensors().0[0].is_nan());
        assert_eq!(n.sensors().0[1], 0.29);
    }
}
