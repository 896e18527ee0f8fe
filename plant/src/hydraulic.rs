//! The hydraulic actuator of one leg as a hydraulic engineer models it: a
//! four-way servo valve, a double-acting cylinder with compressible oil,
//! seal friction, and the drive's inner force (pressure-difference) loop.
//!
//! Equations (H. E. Merritt, *Hydraulic Control Systems*, 1967, ch. 3 and
//! 5; M. Jelali, A. Kroll, *Hydraulic Servo-systems*, 2003, ch. 3):
//!
//! * Valve spool, normalised opening `x_v` in `[-1, 1]`, a second order
//!   with the data sheet's natural frequency and damping:
//!   `x_v'' = w_v^2 (u - x_v) - 2 zeta w_v x_v'`, stopped at `+-1`.
//! * Orifice flow per land, `Q = K_v a f(dp)` with `f(dp) = dp /
//!   sqrt(|dp| + p_lam)` (the turbulent `sqrt(dp)` law, made laminar below
//!   `p_lam` so that its slope stays finite at `dp = 0`), land openings with
//!   an underlap `x_u`: P->A and B->T `max(0, x_u + x_v)`, A->T and P->B
//!   `max(0, x_u - x_v)`. `K_v = Q_N / sqrt(dp_N / 2)` from the rated flow
//!   `Q_N` at the rated valve drop `dp_N` (both lands).
//! * Chambers: `p_A' = beta / V_A (Q_A - A_1 x' - C_i (p_A - p_B) - C_e
//!   p_A)`, `p_B' = beta / V_B (Q_B + A_2 x' + C_i (p_A - p_B) - C_e p_B)`,
//!   `V_A = V_0 + A_1 x`, `V_B = V_0 + A_2 (s - x)`, `x` the piston position
//!   from the retracted end. Pressures are gauge, clamped at 0 (the oil
//!   cavitates; vapour pressure is about -0.1 MPa gauge) from below.
//! * Force on the leg: `F = p_A A_1 - p_B A_2 - F_f(x')`, friction
//!   `F_f = (F_c + (F_s - F_c) exp(-(v / v_s)^2)) tanh(v / v_eps) + b v`
//!   (Coulomb, Stribeck, viscous; `tanh` instead of `sign`).
//! * Drive: every `1 / drive_rate` a PI law on the hydraulic force
//!   `p_A A_1 - p_B A_2` (the drive's pressure transducers), `u = k_p e +
//!   k_i int e + u_ff`, clamped to `[-1, 1]` with the integral frozen
//!   while clamped (anti-windup), held between updates; `u_ff = k_ff x_ff`
//!   is the opening at which the valve passes the flow the piston's motion
//!   takes without changing the hydraulic force (flow feed-forward from the
//!   drive's LVDT position and rate and its pressure transducers, the
//!   inverse valve model of Jelali and Kroll ch. 7): from `dF_h/dt = 0`,
//!   `x_ff = x' (A_1^2/V_A + A_2^2/V_B) / (K_v (A_1 f(dp_A)/V_A + A_2
//!   f(dp_B)/V_B))` with the land drops of the opening's sign (`x' > 0`:
//!   `dp_A = p_s - p_A`, `dp_B = p_B - p_t`; `x' < 0`: `p_A - p_t`, `p_s -
//!   p_B`), made exact with the underlap: the change of opening from the
//!   one that holds the force at rest, through the piecewise-linear valve
//!   gain (both lands open within `|x_v| < x_u`; see
//!   [`LegHydraulics::flow_feedforward_opening`]).
//!   The force the loop is closed on is `F_h - c F_c(x')`, a friction
//!   feed-forward from the drive's LVDT rate: `F_c(v) = (F_c + (F_s - F_c)
//!   exp(-(v / v_s)^2)) tanh(v / v_c)`, the seal model's Coulomb and
//!   Stribeck level (viscous part left out: the seals' damping stays) with
//!   its own, wider smoothing `v_c` ([`HydraulicParams::friction_compensation`],
//!   [`HydraulicParams::compensation_smoothing`]).
//!
//! Integration ([`LegHydraulics::step`]): one sub-step `h` updates the
//! spool semi-implicitly (velocity first), then each chamber pressure by a
//! linearly implicit Euler step: the pressure's own outflow derivative
//! `dQ/dp` is taken implicitly, so the step is stable however small the
//! chamber volume or however steep the orifice law (docs/control.md,
//! "Hydraulic plant").

/// Why a set of hydraulic parameters was rejected (the plant reports it as
/// its own `PlantError`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HydraulicError {
    /// A parameter is NaN or infinite.
    NotFinite(&'static str),
    /// A parameter that must be positive is not.
    NotPositive(&'static str),
    /// A parameter that must not be negative is.
    Negative(&'static str),
    /// Parameters that do not fit together (says which).
    Inconsistent(&'static str),
}

/// Parameters of one hydraulic leg and its drive (all four legs alike).
/// Defaults and where they come from: docs/design.md §2.4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydraulicParams {
    /// Supply pressure (Pa, gauge). Default 4 MPa (Hayward's shoulder).
    pub supply_pressure: f64,
    /// Tank (return) pressure (Pa, gauge). Default 0.
    pub tank_pressure: f64,
    /// Rated flow of the valve (m^3/s) at `rated_drop`. Default 38 l/min
    /// (sized for the legs' 0.19 m/s: docs/control.md, "Drive: the modes
    /// of the loop").
    pub rated_flow: f64,
    /// Valve drop at which `rated_flow` is rated, both lands (Pa). Default
    /// 7 MPa (70 bar, the usual servo-valve rating).
    pub rated_drop: f64,
    /// Spool natural frequency (Hz). Default 200 Hz.
    pub valve_frequency: f64,
    /// Spool damping ratio. Default 0.7.
    pub valve_damping: f64,
    /// Underlap of each land, fraction of the full opening. Default 0.005.
    pub underlap: f64,
    /// Pressure below which the orifice flow is laminar (Pa). Default 0.05 MPa.
    pub laminar_pressure: f64,
    /// Piston diameter (m). Default 40 mm.
    pub bore: f64,
    /// Rod diameter (m). Default 16 mm.
    pub rod: f64,
    /// Stroke (m). Default 0.25 m.
    pub stroke: f64,
    /// Leg length with the piston at the retracted end (m). Default 0.15 m.
    pub retracted_length: f64,
    /// Dead volume of each chamber: ends, drillings, valve ports (m^3).
    /// Default 6 cm^3.
    pub dead_volume: f64,
    /// Effective bulk modulus of the oil (Pa). Default 0.69 GPa.
    pub bulk_modulus: f64,
    /// Internal leakage across the piston (m^3/(s Pa)). Default 1e-13.
    pub internal_leakage: f64,
    /// External leakage of each chamber (m^3/(s Pa)). Default 0.
    pub external_leakage: f64,
    /// Coulomb friction (N). Default 15 N.
    pub coulomb_friction: f64,
    /// Break-away (static) friction (N), at least the Coulomb. Default 25 N.
    pub static_friction: f64,
    /// Stribeck velocity (m/s). Default 0.01 m/s.
    pub stribeck_velocity: f64,
    /// Viscous friction (N s/m). Default 150 N s/m.
    pub viscous_friction: f64,
    /// Velocity of the `tanh` smoothing of the Coulomb term (m/s). Default
    /// 2 mm/s.
    pub friction_smoothing: f64,
    /// Rate of the drive's force loop (Hz). Default 10 kHz.
    pub drive_rate: f64,
    /// Proportional gain of the force loop (valve opening per N). Default
    /// 7.9e-5 /N (2e-4 x 15/38: the loop of the 15 l/min valve, 2.5 ms).
    pub force_kp: f64,
    /// Integral gain of the force loop (valve opening per N s). Default
    /// 0.0063 /(N s) (0.016 x 15/38).
    pub force_ki: f64,
    /// Flow feed-forward of the drive (0 = none, 1 = full): the fraction
    /// of the valve opening that passes the flow the piston's motion takes
    /// at the measured chamber pressures without changing the hydraulic
    /// force (module docs), added to the PI output (the drive measures
    /// `x'` with its LVDT). Default 1 (docs/control.md, "Drive").
    pub flow_feedforward: f64,
    /// Friction compensation of the drive's force loop, `c` in `[0, 1]`:
    /// the loop regulates `F_h - c F_c(x')` to the command, `F_c` the
    /// seals' Coulomb and Stribeck level (module docs) at the drive's LVDT
    /// rate. 0: the pressure-difference loop alone (the seals' friction is
    /// outside it). Default 0 (docs/control.md, "Drive").
    pub friction_compensation: f64,
    /// Velocity of the `tanh` of the friction feed-forward (m/s), at least
    /// `friction_smoothing`: wider than the seals' own so that the
    /// feed-forward's slope at rest stays below the friction's. Default
    /// 10 mm/s.
    pub compensation_smoothing: f64,
    /// Viscous compensation of the drive's force loop, `d` in `[0, 1]`:
    /// the loop also subtracts `d b x'` (the seals' viscous part at the
    /// LVDT rate). With `c = d = 1` and `v_c` equal to the seals' own
    /// smoothing the loop is closed on the leg's load cell (the force the
    /// leg applies, friction included). Default 0 (docs/control.md, "Drive").
    pub viscous_compensation: f64,
    /// Lead `T` (s) of the flow feed-forward: it is evaluated at the
    /// piston velocity `x' + T x''`, `x''` the difference of the LVDT rate
    /// over one drive period (makes up the spool's lag). Default 0.
    pub feedforward_lead: f64,
    /// Sub-steps of the hydraulics per plant step. Default 1 (100 us at the
    /// 10 kHz plant step; 2 and 4 move the sample run's tracking error by
    /// under 1 %, docs/control.md).
    pub substeps: u32,
}

impl Default for HydraulicParams {
    fn default() -> Self {
        HydraulicParams {
            supply_pressure: 4.0e6,
            tank_pressure: 0.0,
            rated_flow: 38.0 / 60_000.0,
            rated_drop: 7.0e6,
            valve_frequency: 200.0,
            valve_damping: 0.7,
            underlap: 0.005,
            laminar_pressure: 5.0e4,
            bore: 0.040,
            rod: 0.016,
            stroke: 0.25,
            retracted_length: 0.15,
            dead_volume: 6.0e-6,
            bulk_modulus: 6.9e8,
            internal_leakage: 1.0e-13,
            external_leakage: 0.0,
            coulomb_friction: 15.0,
            static_friction: 25.0,
            stribeck_velocity: 0.01,
            viscous_friction: 150.0,
            friction_smoothing: 2.0e-3,
            drive_rate: 10_000.0,
            force_kp: 7.9e-5,
            force_ki: 0.0063,
            flow_feedforward: 1.0,
            friction_compensation: 0.0,
            compensation_smoothing: 0.01,
            viscous_compensation: 0.0,
            feedforward_lead: 0.0,
            substeps: 1,
        }
    }
}

/// Upper clamp of a chamber pressure (Pa): far beyond any relief valve, it
/// only keeps a wrong parameter set finite.
const MAX_PRESSURE: f64 = 1.0e9;

impl HydraulicParams {
    /// Piston area `A_1` and annulus area `A_2` (m^2).
    pub fn areas(&self) -> (f64, f64) {
        let a1 = core::f64::consts::PI * 0.25 * self.bore * self.bore;
        let a2 = a1 - core::f64::consts::PI * 0.25 * self.rod * self.rod;
        (a1, a2)
    }

    /// Valve flow coefficient `K_v` (m^3/(s sqrt(Pa))), per land.
    pub fn flow_coefficient(&self) -> f64 {
        self.rated_flow / libm::sqrt(0.5 * self.rated_drop)
    }

    /// The largest push and pull forces the cylinder can make at the
    /// supply pressure (N): `p_s A_1 - p_t A_2`, `p_s A_2 - p_t A_1`.
    pub fn force_capacity(&self) -> (f64, f64) {
        let (a1, a2) = self.areas();
        let (ps, pt) = (self.supply_pressure, self.tank_pressure);
        (ps * a1 - pt * a2, ps * a2 - pt * a1)
    }

    /// Time constant (s) of the force loop linearised at mid-stroke with
    /// the piston held and both chambers at half the supply pressure:
    /// `1 / (k_p K_f)`, `K_f = beta K_v sqrt(p_s / 2) (A_1 / V_A + A_2 /
    /// V_B)` the force rate per unit valve opening. The valve and the
    /// sampling add phase on top (measured: docs/control.md).
    pub fn force_loop_time_constant(&self) -> f64 {
        let (a1, a2) = self.areas();
        let va = self.dead_volume + a1 * 0.5 * self.stroke;
        let vb = self.dead_volume + a2 * 0.5 * self.stroke;
        let dp = 0.5 * (self.supply_pressure - self.tank_pressure);
        let kq = self.flow_coefficient() * libm::sqrt(dp);
        let kf = self.bulk_modulus * kq * (a1 / va + a2 / vb);
        1.0 / (self.force_kp * kf)
    }

    /// Checks every value; `force_limit` is the drive's limit, which the
    /// cylinder must be able to make in both directions.
    pub fn validate(&self, force_limit: f64, dt: f64) -> Result<(), HydraulicError> {
        let all = [
            ("supply_pressure", self.supply_pressure),
            ("tank_pressure", self.tank_pressure),
            ("rated_flow", self.rated_flow),
            ("rated_drop", self.rated_drop),
            ("valve_frequency", self.valve_frequency),
            ("valve_damping", self.valve_damping),
            ("underlap", self.underlap),
            ("laminar_pressure", self.laminar_pressure),
            ("bore", self.bore),
            ("rod", self.rod),
            ("stroke", self.stroke),
            ("retracted_length", self.retracted_length),
            ("dead_volume", self.dead_volume),
            ("bulk_modulus", self.bulk_modulus),
            ("internal_leakage", self.internal_leakage),
            ("external_leakage", self.external_leakage),
            ("coulomb_friction", self.coulomb_friction),
            ("static_friction", self.static_friction),
            ("stribeck_velocity", self.stribeck_velocity),
            ("viscous_friction", self.viscous_friction),
            ("friction_smoothing", self.friction_smoothing),
            ("drive_rate", self.drive_rate),
            ("force_kp", self.force_kp),
            ("force_ki", self.force_ki),
            ("flow_feedforward", self.flow_feedforward),
            ("friction_compensation", self.friction_compensation),
            ("compensation_smoothing", self.compensation_smoothing),
            ("viscous_compensation", self.viscous_compensation),
            ("feedforward_lead", self.feedforward_lead),
        ];
        for (n, v) in all {
            if !v.is_finite() {
                return Err(HydraulicError::NotFinite(n));
            }
        }
        for (n, v) in all {
            let may_be_zero = matches!(
                n,
                "tank_pressure"
                    | "underlap"
                    | "internal_leakage"
                    | "external_leakage"
                    | "coulomb_friction"
                    | "static_friction"
                    | "viscous_friction"
                    | "force_ki"
                    | "flow_feedforward"
                    | "friction_compensation"
                    | "viscous_compensation"
                    | "feedforward_lead"
            );
            if may_be_zero && v < 0.0 {
                return Err(HydraulicError::Negative(n));
            }
            if !may_be_zero && v <= 0.0 {
                return Err(HydraulicError::NotPositive(n));
            }
        }
        if self.substeps == 0 {
            return Err(HydraulicError::NotPositive("substeps"));
        }
        if self.tank_pressure >= self.supply_pressure {
            return Err(HydraulicError::Inconsistent(
                "tank_pressure must be below supply_pressure",
            ));
        }
        if self.rod >= self.bore {
            return Err(HydraulicError::Inconsistent(
                "rod must be thinner than bore",
            ));
        }
        if self.friction_compensation > 1.0 {
            return Err(HydraulicError::Inconsistent(
                "friction_compensation must be in [0, 1]",
            ));
        }
        if self.viscous_compensation > 1.0 {
            return Err(HydraulicError::Inconsistent(
                "viscous_compensation must be in [0, 1]",
            ));
        }
        if self.feedforward_lead * self.drive_rate > 100.0 {
            return Err(HydraulicError::Inconsistent(
                "feedforward_lead must be at most 100 drive periods",
            ));
        }
        if self.compensation_smoothing < self.friction_smoothing {
            return Err(HydraulicError::Inconsistent(
                "compensation_smoothing must be at least friction_smoothing",
            ));
        }
        if self.static_friction < self.coulomb_friction {
            return Err(HydraulicError::Inconsistent(
                "static_friction must be at least coulomb_friction",
            ));
        }
        let (push, pull) = self.force_capacity();
        if !(force_limit < push && force_limit < pull) {
            return Err(HydraulicError::Inconsistent(
                "force_limit must be below what the cylinder makes at the supply pressure \
                 (supply_pressure x the annulus area)",
            ));
        }
        let n = 1.0 / (self.drive_rate * dt / self.substeps as f64);
        if !(n >= 0.999 && libm::fabs(n - libm::round(n)) < 1e-6 * n) {
            return Err(HydraulicError::Inconsistent(
                "drive_rate must divide the sub-step rate (substeps / dt)",
            ));
        }
        Ok(())
    }

    /// Sub-steps between two updates of the drive's force loop.
    pub fn substeps_per_drive_update(&self, dt: f64) -> u32 {
        let n = libm::round(self.substeps as f64 / (self.drive_rate * dt));
        if n >= 1.0 && n < u32::MAX as f64 {
            n as u32
        } else {
            1
        }
    }

    /// Friction force of the seals at piston velocity `v` (N), opposing it.
    pub fn friction(&self, v: f64) -> f64 {
        let r = v / self.stribeck_velocity;
        let level = self.coulomb_friction
            + (self.static_friction - self.coulomb_friction) * libm::exp(-(r * r));
        level * libm::tanh(v / self.friction_smoothing) + self.viscous_friction * v
    }

    /// Piston position (m from the retracted end) of a leg length, clamped
    /// to the stroke.
    pub fn piston_position(&self, length: f64) -> f64 {
        let x = length - self.retracted_length;
        if x.is_nan() {
            0.5 * self.stroke
        } else {
            x.clamp(0.0, self.stroke)
        }
    }

    /// Chamber volumes `(V_A, V_B)` at piston position `x` (m^3).
    pub fn volumes(&self, x: f64) -> (f64, f64) {
        let (a1, a2) = self.areas();
        let x = x.clamp(0.0, self.stroke);
        (
            self.dead_volume + a1 * x,
            self.dead_volume + a2 * (self.stroke - x),
        )
    }
}

/// Flow law of one land: `f(dp) = dp / sqrt(|dp| + p_lam)` and its slope.
fn orifice(dp: f64, p_lam: f64) -> (f64, f64) {
    let a = libm::fabs(dp) + p_lam;
    let root = libm::sqrt(a);
    (dp / root, (0.5 * libm::fabs(dp) + p_lam) / (a * root))
}

/// Flows into chambers A and B (m^3/s) through the valve at opening `xv`
/// and their slopes with respect to their own pressure (`<= 0`).
pub fn valve_flows(p: &HydraulicParams, xv: f64, pa: f64, pb: f64) -> [(f64, f64); 2] {
    let kv = p.flow_coefficient();
    let (ps, pt, pl) = (p.supply_pressure, p.tank_pressure, p.laminar_pressure);
    let open_pos = (p.underlap + xv).max(0.0);
    let open_neg = (p.underlap - xv).max(0.0);
    // A: P->A opens with x_v > 0, A->T with x_v < 0; B the other way.
    let (fa_in, da_in) = orifice(ps - pa, pl);
    let (fa_out, da_out) = orifice(pa - pt, pl);
    let (fb_in, db_in) = orifice(ps - pb, pl);
    let (fb_out, db_out) = orifice(pb - pt, pl);
    [
        (
            kv * (open_pos * fa_in - open_neg * fa_out),
            -kv * (open_pos * da_in + open_neg * da_out),
        ),
        (
            kv * (open_neg * fb_in - open_pos * fb_out),
            -kv * (open_neg * db_in + open_pos * db_out),
        ),
    ]
}

/// The state of one leg's hydraulics and drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LegHydraulics {
    /// Pressure of the piston-side chamber A (Pa, gauge).
    pub pa: f64,
    /// Pressure of the rod-side chamber B (Pa, gauge).
    pub pb: f64,
    /// Spool position, normalised to `[-1, 1]`.
    pub xv: f64,
    /// Spool velocity (1/s).
    pub xv_dot: f64,
    /// The drive's valve command, held between drive updates.
    pub u: f64,
    /// The drive's integral term.
    pub integral: f64,
    /// Sub-steps until the next drive update.
    countdown: u32,
    /// The LVDT rate at the previous drive update (m/s).
    v_prev: f64,
}

impl LegHydraulics {
    /// A leg with the valve closed and chamber pressures that make the
    /// hydraulic force `force` with the pressures centred on half the
    /// supply (clamped into `[tank, supply]`).
    pub fn new(p: &HydraulicParams, force: f64) -> Self {
        let (a1, a2) = p.areas();
        let (ps, pt) = (p.supply_pressure, p.tank_pressure);
        // p_A A_1 - p_B A_2 = F with p_A + p_B = p_s + p_t, so
        // p_A = (F + (p_s + p_t) A_2) / (A_1 + A_2).
        let f = if force.is_finite() { force } else { 0.0 };
        let pa = ((f + (ps + pt) * a2) / (a1 + a2)).clamp(pt, ps);
        let pb = (ps + pt - pa).clamp(pt, ps);
        LegHydraulics {
            pa,
            pb,
            xv: 0.0,
            xv_dot: 0.0,
            u: 0.0,
            integral: 0.0,
            countdown: 0,
            v_prev: 0.0,
        }
    }

    /// The hydraulic force `p_A A_1 - p_B A_2` (N).
    pub fn hydraulic_force(&self, p: &HydraulicParams) -> f64 {
        let (a1, a2) = p.areas();
        self.pa * a1 - self.pb * a2
    }

    /// The force the drive's loop is closed on at piston velocity `v`:
    /// `F_h - d b v - c F_c(v)` ([`HydraulicParams::friction_compensation`],
    /// [`HydraulicParams::viscous_compensation`]).
    pub fn loop_force(&self, p: &HydraulicParams, v: f64) -> f64 {
        let f = self.hydraulic_force(p) - p.viscous_compensation * p.viscous_friction * v;
        if p.friction_compensation > 0.0 {
            let r = v / p.stribeck_velocity;
            let level =
                p.coulomb_friction + (p.static_friction - p.coulomb_friction) * libm::exp(-(r * r));
            f - p.friction_compensation * level * libm::tanh(v / p.compensation_smoothing)
        } else {
            f
        }
    }

    /// The flow feed-forward opening `x_ff` at piston position `x` and
    /// velocity `v` (module docs), limited to `[-1, 1]`: the change of the
    /// opening, from the one that holds the hydraulic force at rest, that
    /// passes the flow the motion takes, with the valve's underlap: within
    /// `|x_v| < x_u` both lands of a chamber are open and the flow gain is
    /// the sum of both (about twice the gain beyond the underlap), so an
    /// inverse that ignored the underlap would feed twice the flow forward
    /// at low speed (docs/control.md, "Drive: the modes of the loop").
    pub fn flow_feedforward_opening(&self, p: &HydraulicParams, x: f64, v: f64) -> f64 {
        if v == 0.0 {
            return 0.0;
        }
        let (a1, a2) = p.areas();
        let (va, vb) = p.volumes(x);
        let (ps, pt, pl) = (p.supply_pressure, p.tank_pressure, p.laminar_pressure);
        // The land drops, at least the laminar pressure (no flow across a
        // closed drop: then the loop, not the feed-forward, acts).
        let f = |dp: f64| orifice(dp.max(pl), pl).0;
        // Force-rate gains of the lands that open with x_v > 0 (P->A,
        // B->T) and with x_v < 0 (A->T, P->B), per unit opening and K_v.
        let c_pos = a1 * f(ps - self.pa) / va + a2 * f(self.pb - pt) / vb;
        let c_neg = a1 * f(self.pa - pt) / va + a2 * f(ps - self.pb) / vb;
        let kv = p.flow_coefficient();
        let xu = p.underlap;
        // g(x_v) = A_1 Q_A / V_A - A_2 Q_B / V_B (over K_v) is piecewise
        // linear: slope c_pos + c_neg within the underlap, c_pos above it,
        // c_neg below it. x_0: g = 0 (the opening at rest); x_t: g equals
        // the motion's share `v (A_1^2/V_A + A_2^2/V_B) / K_v`.
        let target = v * (a1 * a1 / va + a2 * a2 / vb) / kv;
        let x0 = -xu * (c_pos - c_neg) / (c_pos + c_neg);
        let xt = if target > 2.0 * xu * c_pos {
            target / c_pos - xu
        } else if target < -2.0 * xu * c_neg {
            target / c_neg + xu
        } else {
            (target - xu * (c_pos - c_neg)) / (c_pos + c_neg)
        };
        let x_ff = xt - x0;
        if x_ff.is_finite() {
            x_ff.clamp(-1.0, 1.0)
        } else {
            0.0
        }
    }

    /// The drive's force loop at one update: PI on `f_cmd - F_loop`.
    fn drive_update(&mut self, p: &HydraulicParams, f_cmd: f64, x: f64, v: f64, period: f64) {
        let e = f_cmd - self.loop_force(p, v);
        let v_lead = v + p.feedforward_lead * (v - self.v_prev) / period;
        self.v_prev = v;
        let ff = if p.flow_feedforward > 0.0 {
            p.flow_feedforward * self.flow_feedforward_opening(p, x, v_lead)
        } else {
            0.0
        };
        let raw = p.force_kp * e + self.integral + ff;
        let saturated_same_way = (raw >= 1.0 && e > 0.0) || (raw <= -1.0 && e < 0.0);
        if !saturated_same_way {
            self.integral = (self.integral + p.force_ki * e * period).clamp(-1.0, 1.0);
        }
        let u = p.force_kp * e + self.integral + ff;
        self.u = if u.is_finite() {
            u.clamp(-1.0, 1.0)
        } else {
            0.0
        };
    }

    /// Advances one sub-step `h` with the force command `f_cmd` (N, already
    /// limited), the piston at `x` (m from the retracted end) moving at
    /// `v` (m/s); the drive updates every `every` sub-steps. The force the
    /// leg then applies is [`LegHydraulics::leg_force`]. Non-finite inputs
    /// are treated as zero command, mid-stroke and rest.
    pub fn step(&mut self, p: &HydraulicParams, f_cmd: f64, x: f64, v: f64, h: f64, every: u32) {
        let f_cmd = if f_cmd.is_finite() { f_cmd } else { 0.0 };
        let x = if x.is_finite() { x } else { 0.5 * p.stroke };
        let v = if v.is_finite() { v } else { 0.0 };
        if self.countdown == 0 {
            self.drive_update(p, f_cmd, x, v, h * every as f64);
            self.countdown = every.max(1);
        }
        self.countdown -= 1;
        // Spool: semi-implicit Euler, stopped at the ends.
        let w = 2.0 * core::f64::consts::PI * p.valve_frequency;
        let acc = w * w * (self.u - self.xv) - 2.0 * p.valve_damping * w * self.xv_dot;
        self.xv_dot += h * acc;
        self.xv += h * self.xv_dot;
        if self.xv > 1.0 || self.xv < -1.0 {
            self.xv = self.xv.clamp(-1.0, 1.0);
            self.xv_dot = 0.0;
        }
        // Chambers: linearly implicit Euler on each pressure.
        let (a1, a2) = p.areas();
        let (va, vb) = p.volumes(x);
        let [(qa, dqa), (qb, dqb)] = valve_flows(p, self.xv, self.pa, self.pb);
        let (ci, ce) = (p.internal_leakage, p.external_leakage);
        let leak = ci * (self.pa - self.pb);
        let ra = qa - a1 * v - leak - ce * self.pa;
        let rb = qb + a2 * v + leak - ce * self.pb;
        let ka = h * p.bulk_modulus / va;
        let kb = h * p.bulk_modulus / vb;
        let pa = self.pa + ka * ra / (1.0 + ka * (ci + ce - dqa));
        let pb = self.pb + kb * rb / (1.0 + kb * (ci + ce - dqb));
        self.pa = clamp_pressure(pa, self.pa);
        self.pb = clamp_pressure(pb, self.pb);
    }

    /// The force the leg applies at piston velocity `v` (N).
    pub fn leg_force(&self, p: &HydraulicParams, v: f64) -> f64 {
        let v = if v.is_finite() { v } else { 0.0 };
        self.hydraulic_force(p) - p.friction(v)
    }
}

/// Clamps a new pressure to `[0, MAX_PRESSURE]`; a non-finite one keeps the
/// old value.
fn clamp_pressure(p: f64, old: f64) -> f64 {
    if p.is_finite() {
        p.clamp(0.0, MAX_PRESSURE)
    } else {
        old
    }
}
