//! The controller node as an STM32F405 application (issue 15, first
//! version): the clocks and TIM2 set through their registers with integer
//! constants (RM0090), stm32f4xx-hal for the GPIO and bxCAN (CAN1 on PB8 RX /
//! PB9 TX at 1 Mbit/s), the core's `f32` controller and the CANopen master
//! exactly as the QEMU harness runs them (`shoulder_firmware::node`), paced by
//! a 1 kHz TIM2 update interrupt. Built in CI
//! (`cargo build --release --target thumbv7em-none-eabihf --features stm32
//! --bin stm32f405`); not yet run on a board (docs/firmware.md).
//!
//! Received frames: the CAN1 RX FIFO 0 interrupt (the highest priority)
//! copies each into a fixed-capacity single-producer single-consumer queue
//! (`heapless::spsc`, [`RX_QUEUE`] frames; a full queue counts the frame in
//! `RX_DROPPED`); the main loop drains it into the master. Priorities as
//! docs/integration.md says: CAN RX above TIM2 (which only sets the tick),
//! the cycle in thread mode.
//!
//! One cycle (main loop, after the TIM2 interrupt set the tick): the master's
//! poll (heartbeat, timeouts) and SYNC are sent; the queued frames are fed
//! to the master as they come; once the four feedback TPDOs of the cycle
//! are in, the controller runs and the setpoint RPDO is sent. Before
//! Operational only the master's poll runs (boot-up, SDO configuration,
//! NMT start).
#![cfg_attr(target_os = "none", no_std, no_main)]

#[cfg(not(target_os = "none"))]
fn main() {}

#[cfg(target_os = "none")]
mod app {
    use core::sync::atomic::{AtomicBool, AtomicU32, Ordering};
    use cortex_m_rt::entry;
    use embedded_can::Frame as _;
    use shoulder_canopen::master::{Master, MasterConfig, Phase};
    use shoulder_canopen::CanFrame;
    use shoulder_core::control::FkMethod;
    use shoulder_core::dynamics::DynamicsParams;
    use shoulder_core::geometry::GeometryParams;
    use shoulder_core::trajectory::{DesiredState, Trajectory};
    use shoulder_core::{Controller, ControllerParams, Dynamics, Geometry, LegLengths};
    use stm32f4xx_hal::pac::{self, interrupt, Interrupt};
    use stm32f4xx_hal::prelude::*;

    /// Set by the TIM2 update interrupt every millisecond.
    static TICK: AtomicBool = AtomicBool::new(false);
    /// Milliseconds since start (the master's clock is this x 1000 µs).
    static MILLIS: AtomicU32 = AtomicU32::new(0);

    /// Frames the receive queue holds (less one: heapless' ring keeps a slot
    /// free): four drives' feedback, heartbeats and SDO answers of several
    /// cycles.
    const RX_QUEUE: usize = 32;
    /// CAN1's receive FIFO 0, handed to its interrupt.
    type Rx = bxcan::Rx0<stm32f4xx_hal::can::Can<pac::CAN1>>;
    /// The receive queue: written by CAN1_RX0, read by the main loop.
    static mut RX_FRAMES: heapless::spsc::Queue<CanFrame, RX_QUEUE> = heapless::spsc::Queue::new();
    /// The interrupt's half: the FIFO and the queue's producer.
    static mut RX: Option<(Rx, heapless::spsc::Producer<'static, CanFrame>)> = None;
    /// Frames lost: the queue full, or the FIFO overrun.
    static RX_DROPPED: AtomicU32 = AtomicU32::new(0);
    /// NVIC priorities (the STM32F4 implements the top 4 bits; lower is
    /// more urgent): CAN RX above the 1 kHz timer.
    const PRIO_CAN_RX: u8 = 0x10;
    const PRIO_TIM2: u8 = 0x20;

    /// CAN_BTR for 1 Mbit/s from PCLK1 = 42 MHz: prescaler 3 (14 MHz, tq =
    /// 71.4 ns), 1 + 11 + 2 = 14 tq per bit, SJW 1, sample point 85.7 %
    /// (CiA 301 recommends 87.5 % at 1 Mbit/s; 12/14 is the nearest with
    /// this prescaler). Fields per RM0090 §32.9.2 (CAN_BTR: BRP[9:0] =
    /// prescaler - 1, TS1[19:16] = 11 - 1, TS2[22:20] = 2 - 1, SJW[25:24] = 0).
    const BTR_1MBIT_42MHZ: u32 = (1 << 20) | (10 << 16) | 2;

    /// The clocks as integer constants (RM0090 §6.3; the HAL's `freeze`
    /// searches PLL settings in software floating point: 2.5 KB of flash
    /// and soft double). PLLCFGR: PLLM = 8 (1 MHz from the 8 MHz crystal),
    /// PLLN = 336, PLLP = 2 (168 MHz), PLLQ = 7 (48 MHz), PLLSRC = HSE,
    /// bit 29 reserved (kept at its reset value, 1).
    const PLLCFGR_168MHZ: u32 = 8 | (336 << 6) | (1 << 22) | (7 << 24) | (1 << 29);
    /// CFGR: AHB /1, APB1 /4 (42 MHz), APB2 /2 (84 MHz); SW = PLL is set
    /// after.
    const CFGR_PRESCALERS: u32 = (0b101 << 10) | (0b100 << 13);
    /// FLASH_ACR: 5 wait states (150 < 168 MHz <= 180 MHz at 2.7-3.6 V,
    /// RM0090 table 10), prefetch, instruction and data caches.
    const FLASH_ACR_5WS: u32 = 5 | (1 << 8) | (1 << 9) | (1 << 10);
    /// TIM2 (APB1 timer clock 2 x 42 = 84 MHz): prescaler 84 (1 MHz),
    /// auto-reload 1000: an update every 1 ms.
    const TIM2_PSC: u32 = 84 - 1;
    const TIM2_ARR: u32 = 1000 - 1;

    /// 168 MHz from the 8 MHz crystal through the main PLL (the reset
    /// state: HSI, voltage scale 1).
    fn clocks_168mhz(rcc: &pac::RCC, flash: &pac::FLASH) {
        const HSEON: u32 = 1 << 16;
        const HSERDY: u32 = 1 << 17;
        const PLLON: u32 = 1 << 24;
        const PLLRDY: u32 = 1 << 25;
        // SAFETY (every `bits` below): whole-register values of RM0090 §6.3
        // and §3.9, reserved bits at their reset values.
        rcc.cr().modify(|r, w| unsafe { w.bits(r.bits() | HSEON) });
        while rcc.cr().read().bits() & HSERDY == 0 {}
        rcc.pllcfgr().write(|w| unsafe { w.bits(PLLCFGR_168MHZ) });
        rcc.cr().modify(|r, w| unsafe { w.bits(r.bits() | PLLON) });
        while rcc.cr().read().bits() & PLLRDY == 0 {}
        flash.acr().write(|w| unsafe { w.bits(FLASH_ACR_5WS) });
        while flash.acr().read().bits() & 0b111 != 5 {}
        rcc.cfgr().write(|w| unsafe { w.bits(CFGR_PRESCALERS) });
        rcc.cfgr()
            .write(|w| unsafe { w.bits(CFGR_PRESCALERS | 0b10) });
        while (rcc.cfgr().read().bits() >> 2) & 0b11 != 0b10 {}
    }

    /// TIM2's update interrupt every millisecond (not yet unmasked).
    fn tim2_1khz(rcc: &pac::RCC, tim: &pac::TIM2) {
        rcc.apb1enr().modify(|r, w| unsafe { w.bits(r.bits() | 1) });
        // SAFETY: register values of RM0090 §18.4 (PSC, ARR; EGR.UG loads
        // the prescaler; DIER.UIE; CR1.CEN).
        unsafe {
            tim.psc().write(|w| w.bits(TIM2_PSC));
            tim.arr().write(|w| w.bits(TIM2_ARR));
            tim.egr().write(|w| w.bits(1));
            tim.sr().write(|w| w.bits(0));
            tim.dier().write(|w| w.bits(1));
            tim.cr1().write(|w| w.bits(1));
        }
    }

    fn to_bx(f: &CanFrame) -> Option<bxcan::Frame> {
        let id = match f.id() {
            embedded_can::Id::Standard(s) => bxcan::StandardId::new(s.as_raw())?,
            embedded_can::Id::Extended(_) => return None,
        };
        Some(bxcan::Frame::new_data(id, bxcan::Data::new(f.data())?))
    }

    fn from_bx(f: &bxcan::Frame) -> Option<CanFrame> {
        let bxcan::Id::Standard(id) = f.id() else {
            return None;
        };
        CanFrame::standard(id.as_raw(), f.data().map_or(&[][..], |d| &d[..]))
    }

    /// The application's `log` sink: the last [`LOG_SLOTS`] records (level,
    /// millisecond, message) in a ring a debugger (or a later CAN/UART
    /// drain) reads. No formatting: a record keeps its message only when it
    /// is a literal (`Arguments::as_str`), so the image links no `core::fmt`
    /// (scripts/firmware-qemu.sh checks it); log only literals.
    struct RingLog;

    /// Records the ring holds.
    const LOG_SLOTS: usize = 32;

    /// One record: level, millisecond, message.
    type LogRecord = (log::Level, u32, &'static str);

    /// The ring and its next slot (written inside critical sections).
    static LOG_RING: cortex_m::interrupt::Mutex<
        core::cell::RefCell<([Option<LogRecord>; LOG_SLOTS], usize)>,
    > = cortex_m::interrupt::Mutex::new(core::cell::RefCell::new(([None; LOG_SLOTS], 0)));

    impl log::Log for RingLog {
        fn enabled(&self, _: &log::Metadata) -> bool {
            true
        }
        fn log(&self, record: &log::Record) {
            let msg = record
                .args()
                .as_str()
                .unwrap_or("(formatted message dropped)");
            let now = MILLIS.load(Ordering::Relaxed);
            cortex_m::interrupt::free(|cs| {
                if let Ok(mut r) = LOG_RING.borrow(cs).try_borrow_mut() {
                    let (ring, next) = &mut *r;
                    if let Some(slot) = ring.get_mut(*next % LOG_SLOTS) {
                        *slot = Some((record.level(), now, msg));
                    }
                    *next = next.wrapping_add(1);
                }
            });
        }
        fn flush(&self) {}
    }

    static LOGGER: RingLog = RingLog;

    #[interrupt]
    fn CAN1_RX0() {
        // SAFETY: RX is written once before this interrupt is unmasked and
        // only this handler touches it afterwards.
        #[allow(static_mut_refs)]
        let Some((rx, queue)) = (unsafe { RX.as_mut() }) else {
            return;
        };
        // Empty the FIFO (that clears the interrupt condition).
        loop {
            match rx.receive() {
                Ok(f) => {
                    if let Some(f) = from_bx(&f) {
                        if queue.enqueue(f).is_err() {
                            RX_DROPPED.fetch_add(1, Ordering::Relaxed);
                        }
                    }
                }
                Err(nb::Error::Other(_)) => {
                    // Overrun: a frame was lost in the FIFO.
                    RX_DROPPED.fetch_add(1, Ordering::Relaxed);
                }
                Err(nb::Error::WouldBlock) => break,
            }
        }
    }

    #[interrupt]
    fn TIM2() {
        // SAFETY: only this handler touches TIM2 once it is unmasked;
        // writing 0 to SR clears UIF.
        unsafe { (*pac::TIM2::ptr()).sr().write(|w| w.bits(0)) };
        MILLIS.fetch_add(1, Ordering::Relaxed);
        TICK.store(true, Ordering::Release);
    }

    fn halt() -> ! {
        loop {
            cortex_m::asm::wfi();
        }
    }

    #[entry]
    fn main() -> ! {
        let (Some(dp), Some(mut cp)) = (pac::Peripherals::take(), cortex_m::Peripherals::take())
        else {
            halt()
        };
        if log::set_logger(&LOGGER).is_ok() {
            log::set_max_level(log::LevelFilter::Info);
        }
        log::info!("shoulder node: start");
        // 8 MHz crystal, 168 MHz system clock, APB1 42 MHz (RM0090 §6).
        clocks_168mhz(&dp.RCC, &dp.FLASH);
        let gpiob = dp.GPIOB.split();
        let mut can = {
            let can = dp.CAN1.can((gpiob.pb9, gpiob.pb8));
            bxcan::Can::builder(can)
                .set_bit_timing(BTR_1MBIT_42MHZ)
                .enable()
        };
        can.modify_filters().enable_bank(
            0,
            bxcan::Fifo::Fifo0,
            bxcan::filter::Mask32::accept_all(),
        );
        can.enable_interrupt(bxcan::Interrupt::Fifo0MessagePending);
        let (mut tx, rx, _) = can.split();
        // SAFETY: before the interrupts are unmasked; the queue is split
        // once, its halves go to one context each.
        #[allow(static_mut_refs)]
        let mut rx_queue = unsafe {
            let (producer, consumer) = RX_FRAMES.split();
            RX = Some((rx, producer));
            consumer
        };

        let g = Geometry::<f32>::new(&GeometryParams::default()).ok();
        let d = g.and_then(|g| Dynamics::new(g, &DynamicsParams::default()).ok());
        let (Some(g), Some(d)) = (g, d) else { halt() };
        let Ok(trajectory) = shoulder_core::trajectory::samples::tracking::<f32>(&g) else {
            halt()
        };
        let params = ControllerParams::<f32> {
            fk: FkMethod::ClosedForm,
            ..ControllerParams::default()
        };
        let Ok(mut controller) = Controller::new(d, params) else {
            halt()
        };
        let mut master = Master::new(MasterConfig {
            cycle_period_us: 1000,
            ..MasterConfig::default()
        });

        tim2_1khz(&dp.RCC, &dp.TIM2);
        // SAFETY: the interrupts are still masked; the priorities are set
        // before they are unmasked.
        unsafe {
            cp.NVIC.set_priority(Interrupt::CAN1_RX0, PRIO_CAN_RX);
            cp.NVIC.set_priority(Interrupt::TIM2, PRIO_TIM2);
            cortex_m::peripheral::NVIC::unmask(Interrupt::CAN1_RX0);
            cortex_m::peripheral::NVIC::unmask(Interrupt::TIM2);
        }

        master.begin(0);
        let mut start_ms: Option<u32> = None;
        let mut waiting = false;
        loop {
            let now_ms = MILLIS.load(Ordering::Relaxed);
            let now = u64::from(now_ms) * 1000;
            // Everything received goes to the master.
            while let Some(f) = rx_queue.dequeue() {
                master.on_frame(&f, now);
            }
            if waiting && master.cycle_complete() {
                waiting = false;
                let mut lengths = [0.0f32; 4];
                let mut forces = [0.0f32; 4];
                for (i, fb) in master.feedback().iter().enumerate() {
                    if let Some(fb) = fb {
                        lengths[i] = fb.position::<f32>();
                        forces[i] = fb.force::<f32>();
                    }
                }
                let t = now_ms.wrapping_sub(start_ms.unwrap_or(now_ms)) as f32 * 1e-3;
                let desired: DesiredState<f32> =
                    Trajectory::sample(&trajectory, trajectory.start_time() + t);
                let out = controller.update_with(
                    &shoulder_core::fk::ClosedForm,
                    &LegLengths(lengths),
                    &forces,
                    &desired,
                );
                if out.status.saturated {
                    master.note_upstream_saturation();
                }
                if let Ok((frames, _)) = master.setpoints::<CanFrame, f32>(&out.setpoints.0, now) {
                    for b in frames.iter().filter_map(to_bx) {
                        let _ = tx.transmit(&b);
                    }
                }
            }
            if !TICK.swap(false, Ordering::Acquire) {
                // Sleep until the next interrupt unless a frame or a tick
                // came in since the checks: with interrupts masked, WFI
                // still wakes on a pending one, which runs after `free`.
                cortex_m::interrupt::free(|_| {
                    if !rx_queue.ready() && !TICK.load(Ordering::Acquire) {
                        cortex_m::asm::wfi();
                    }
                });
                continue;
            }
            // A new millisecond: the master's own frames, then the SYNC.
            let (out, _) = master.poll::<CanFrame>(now);
            for f in out.iter().filter_map(to_bx) {
                let _ = nb::block!(tx.transmit(&f));
            }
            if matches!(master.phase(), Phase::Operational) {
                if waiting {
                    log::warn!("cycle missed: feedback incomplete at the tick");
                    controller.cycle_missed();
                }
                if start_ms.is_none() {
                    log::info!("master Operational: cycles start");
                }
                start_ms.get_or_insert(now_ms);
                if let Some(s) = master.sync::<CanFrame>(now).as_ref().and_then(to_bx) {
                    let _ = nb::block!(tx.transmit(&s));
                    waiting = true;
                }
            }
        }
    }

    #[panic_handler]
    fn panic(_: &core::panic::PanicInfo) -> ! {
        halt()
    }
}
