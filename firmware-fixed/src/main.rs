//! A bare-metal binary for a Cortex-M3 (`thumbv7m-none-eabi`, no FPU) that
//! runs the integer-only learned FK (MLP and ANFIS) on lengths read from a volatile
//! location, so the optimiser keeps all of it. `scripts/check-soft-float.sh`
//! links it and checks that no soft-float routine (`__aeabi_f*`,
//! `__aeabi_d*`, `__addsf3`, ...) is in the image.
#![no_std]
#![no_main]

use core::panic::PanicInfo;
use shoulder_core::learned::fixed::{FixedDense, FixedLearnedFk, FixedMlp2};
use shoulder_core::learned::mlp::Activation;

mod model;

/// The input and output "registers".
static mut LENGTHS_UM: [i32; 4] = [287_714; 4];
static mut THETA_URAD: [i32; 3] = [0; 3];

#[no_mangle]
pub extern "C" fn _start() -> ! {
    let fk: &FixedLearnedFk<FixedMlp2<{ model::H1 }, { model::H2 }>> = &model::MODEL;
    loop {
        // SAFETY: single-threaded bare metal; volatile so the reads and
        // writes are not optimised away.
        let l = unsafe { core::ptr::read_volatile(&raw const LENGTHS_UM) };
        let est = fk.infer(&l);
        unsafe { core::ptr::write_volatile(&raw mut THETA_URAD, est.theta_urad) };
        let est = model::ANFIS.infer(&l);
        unsafe { core::ptr::write_volatile(&raw mut THETA_URAD, est.theta_urad) };
        #[cfg(feature = "float")]
        float_path(&l);
    }
}

#[cfg(feature = "float")]
fn float_path(l: &[i32; 4]) {
    use shoulder_core::learned::mlp::{Dense, Mlp1};
    use shoulder_core::learned::Network;
    let net = Mlp1::<f32, 4, 2, 3> {
        activation: Activation::Tanh,
        hidden: Dense {
            weights: [[1.0; 4]; 2],
            bias: [0.0; 2],
        },
        output: Dense {
            weights: [[1.0; 2]; 3],
            bias: [0.0; 3],
        },
    };
    let x = [l[0] as f32, l[1] as f32, l[2] as f32, l[3] as f32];
    let y = net.evaluate(&x);
    unsafe {
        core::ptr::write_volatile(&raw mut THETA_URAD, [y[0] as i32, y[1] as i32, y[2] as i32])
    };
}

#[allow(dead_code)]
const _: Activation = Activation::Tanh;
#[allow(dead_code)]
const _: Option<FixedDense<1, 1>> = None;

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    loop {}
}
