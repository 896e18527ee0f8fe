//! The figures of seed 000 (Sadjadian, Taghirad & Fatehi), for the tables
//! that show them beside ours.
//!
//! Table I and II report training performance (MSE, SSE, MAE pooled over the
//! three angles, and training time on a 2 GHz Pentium 4 with MATLAB R14);
//! Table V reports per-angle tracking errors on the sample trajectory (200
//! samples). SSE depends on the sample count, so only MSE, MAE and Emax are
//! comparable across data sets.

/// A row of Table I or II.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainingRow {
    /// Row label as in the paper (`S=34`, `S1=12 S2=15`, `RBF1`).
    pub label: &'static str,
    /// Hidden sizes (empty for the RBF rows).
    pub hidden: &'static [usize],
    /// Training time (s).
    pub time_s: f64,
    /// MSE (rad^2).
    pub mse: f64,
    /// SSE (rad^2).
    pub sse: f64,
    /// MAE (rad).
    pub mae: f64,
}

/// Table I, one hidden layer.
pub const TABLE_I_ONE: [TrainingRow; 5] = [
    row("S=27", &[27], 7.3e3, 2.8e-5, 0.644, 0.0037),
    row("S=29", &[29], 8.2e3, 2.9e-5, 0.66, 0.0035),
    row("S=30", &[30], 8.6e3, 1.9e-5, 0.428, 0.0028),
    row("S=34", &[34], 1e4, 1.1e-5, 0.242, 0.0022),
    row("S=35", &[35], 1.1e4, 1.1e-5, 0.26, 0.0022),
];

/// Table I, two hidden layers.
pub const TABLE_I_TWO: [TrainingRow; 5] = [
    row("S1=10 S2=15", &[10, 15], 9.5e3, 6.8e-6, 0.154, 0.0018),
    row("S1=12 S2=15", &[12, 15], 2.9e4, 2.8e-6, 0.062, 0.0011),
    row("S1=17 S2=15", &[17, 15], 6.1e4, 8.1e-7, 0.018, 6e-4),
    row("S1=17 S2=9", &[17, 9], 1e4, 5.6e-6, 0.12, 0.0016),
    row("S1=17 S2=12", &[17, 12], 2.3e4, 1.9e-6, 0.044, 9e-4),
];

/// Table II (RBF).
pub const TABLE_II: [TrainingRow; 2] = [
    row("RBF1", &[], 750.0, 1.3e-5, 0.1, 0.0019),
    row("RBF2", &[], 680.0, 9.9e-6, 0.074, 0.0017),
];

/// Table III (PNN, numl 10, rempd 14): training MSE per angle
/// (theta_x, theta_y, theta_z), rad^2; the `mse` of these rows is their mean
/// (the paper gives no SSE or MAE: NaN).
pub const TABLE_III: [(TrainingRow, [f64; 3]); 4] = [
    (
        row("bilinear", &[], 32.828, 2.6e-4, f64::NAN, f64::NAN),
        [2.7e-5, 6.1e-4, 1.8e-4],
    ),
    (
        row("biquadratic", &[], 124.172, 3.6e-7, f64::NAN, f64::NAN),
        [6.3e-8, 8e-7, 2.3e-7],
    ),
    (
        row("bicubic", &[], 226.6, 1.1e-7, f64::NAN, f64::NAN),
        [5.1e-9, 2e-7, 1.1e-7],
    ),
    (
        row(
            "biquadratic-to-bicubic",
            &[],
            227.0,
            6.0e-7,
            f64::NAN,
            f64::NAN,
        ),
        [2.9e-7, 7.8e-7, 7.3e-7],
    ),
];

/// Table IV (ANFIS, 2 epochs, 1500 samples): training MSE per angle, rad^2;
/// `mse` is their mean.
pub const TABLE_IV: (TrainingRow, [f64; 3]) = (
    row("ANFIS 2 epochs", &[], 195.0, 3.7e-6, f64::NAN, f64::NAN),
    [3.3e-6, 5.1e-6, 2.8e-6],
);

const fn row(
    label: &'static str,
    hidden: &'static [usize],
    time_s: f64,
    mse: f64,
    sse: f64,
    mae: f64,
) -> TrainingRow {
    TrainingRow {
        label,
        hidden,
        time_s,
        mse,
        sse,
        mae,
    }
}

/// A block of Table V: per-angle `[Emax, SSE, MSE, MAE]` on the sample
/// trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackingRow {
    /// Row label as in the paper.
    pub label: &'static str,
    /// theta_x, theta_y, theta_z; each `[Emax, SSE, MSE, MAE]`.
    pub per_angle: [[f64; 4]; 3],
}

/// Table V, the MLP with one hidden layer of 34 units.
pub const TABLE_V_MLP1: TrackingRow = TrackingRow {
    label: "MLP S=34",
    per_angle: [
        [0.054, 0.124, 6.1e-4, 0.017],
        [0.045, 0.056, 2.8e-4, 0.011],
        [0.03, 0.025, 1.3e-4, 0.007],
    ],
};

/// Table V, the MLP with hidden layers of 12 and 15 units.
pub const TABLE_V_MLP2: TrackingRow = TrackingRow {
    label: "MLP S1=12 S2=15",
    per_angle: [
        [0.028, 0.032, 1.6e-4, 0.009],
        [0.03, 0.069, 3.4e-4, 0.014],
        [0.032, 0.054, 2.7e-4, 0.012],
    ],
};

/// Table V, the RBF network.
pub const TABLE_V_RBF: TrackingRow = TrackingRow {
    label: "RBF",
    per_angle: [
        [0.018, 0.019, 9.9e-5, 0.008],
        [0.017, 0.016, 8.3e-5, 0.007],
        [0.1, 0.53, 0.002, 0.033],
    ],
};

/// Table V, the PNN (biquadratic to bicubic, numl 10, rempd 14). The
/// extraction prints theta_y's Emax as 0.001, below its own MAE of 0.01: a
/// typo in the paper; kept as printed.
pub const TABLE_V_PNN: TrackingRow = TrackingRow {
    label: "PNN Biquadratic/Bicubic numl=10 rempd=14",
    per_angle: [
        [0.009, 0.008, 4e-5, 0.006],
        [0.001, 0.021, 1e-4, 0.01],
        [0.014, 0.017, 8.6e-5, 0.008],
    ],
};

/// Table V, ANFIS with 3 bell functions per input.
pub const TABLE_V_ANFIS: TrackingRow = TrackingRow {
    label: "ANFIS (3 MF for each input)",
    per_angle: [
        [1.9e-3, 2.7e-4, 1.3e-6, 9.3e-4],
        [2.5e-3, 5.7e-4, 2.9e-6, 1.6e-3],
        [1.4e-3, 6.1e-4, 3.0e-6, 1.3e-3],
    ],
};

impl TrackingRow {
    /// The worst per-angle Emax (rad), the figure the 10x goal is set against.
    pub fn worst_emax(&self) -> f64 {
        self.per_angle.iter().map(|a| a[0]).fold(0.0, f64::max)
    }
}
