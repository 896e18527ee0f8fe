//! The parameter-file sections of issue 17: the drive model of `[plant]`,
//! `[hydraulic]` (the valve-controlled cylinders) and `[payload]` (the
//! body the platform carries).

use serde::{Deserialize, Serialize};
use shoulder_core::dynamics::PayloadParams;
use shoulder_plant::hydraulic::HydraulicParams;
use shoulder_plant::PlantModel;

/// `[plant] model` as it appears in the parameter file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum PlantModelSetting {
    /// A force source behind a first-order lag (`force_lag`).
    #[default]
    ForceSource,
    /// Servo valves and cylinders with the drives' force loops (`[hydraulic]`).
    Hydraulic,
}

impl PlantModelSetting {
    /// The core's enum.
    pub fn to_core(self) -> PlantModel {
        match self {
            PlantModelSetting::ForceSource => PlantModel::ForceSource,
            PlantModelSetting::Hydraulic => PlantModel::Hydraulic,
        }
    }
}

/// `[payload]`: a rigid body fixed to the platform (docs/design.md §2.2).
///
/// Leaving the section out gives the documented default, the light arm
/// ([`PayloadParams::light_arm`]). A `[payload]` section describes the
/// whole body: a key it leaves out is zero, so `[payload]` with `mass = 0.0`
/// (or an empty `[payload]`) is no payload, and `mass = 5.0` with a `com` and
/// no `inertia` is a point mass.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PayloadSection {
    /// Mass (kg); 0 = no payload.
    #[serde(default)]
    pub mass: f64,
    /// Centre of mass from C1 in the platform frame (m).
    #[serde(default)]
    pub com: [f64; 3],
    /// Principal inertia about the centre of mass, platform axes (kg m^2).
    #[serde(default)]
    pub inertia: [f64; 3],
}

impl Default for PayloadSection {
    /// The light arm (issue 17's documented default payload).
    fn default() -> Self {
        PayloadSection::from_core(&PayloadParams::light_arm())
    }
}

impl PayloadSection {
    /// No payload (`[payload] mass = 0.0`).
    pub const NONE: PayloadSection = PayloadSection {
        mass: 0.0,
        com: [0.0; 3],
        inertia: [0.0; 3],
    };

    /// The section holding the core's payload.
    pub fn from_core(p: &PayloadParams) -> Self {
        PayloadSection {
            mass: p.mass,
            com: p.com,
            inertia: p.inertia,
        }
    }

    /// The core's parameter struct.
    pub fn to_core(&self) -> PayloadParams {
        PayloadParams {
            mass: self.mass,
            com: self.com,
            inertia: self.inertia,
        }
    }
}

/// `[hydraulic]`: the valve-controlled cylinders of `[plant] model =
/// "hydraulic"` (docs/design.md §2.4; units Pa, m, m^3, s, N, Hz).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HydraulicSection {
    /// Supply pressure (Pa, gauge).
    pub supply_pressure: f64,
    /// Tank (return) pressure (Pa, gauge).
    pub tank_pressure: f64,
    /// Rated flow of the valve (m^3/s) at `rated_drop`.
    pub rated_flow: f64,
    /// Valve drop at which `rated_flow` is rated, both lands (Pa).
    pub rated_drop: f64,
    /// Spool natural frequency (Hz).
    pub valve_frequency: f64,
    /// Spool damping ratio.
    pub valve_damping: f64,
    /// Underlap of each land, fraction of the full opening.
    pub underlap: f64,
    /// Pressure below which the orifice flow is laminar (Pa).
    pub laminar_pressure: f64,
    /// Piston diameter (m).
    pub bore: f64,
    /// Rod diameter (m).
    pub rod: f64,
    /// Stroke (m).
    pub stroke: f64,
    /// Leg length with the piston at the retracted end (m).
    pub retracted_length: f64,
    /// Dead volume of each chamber: ends, drillings, valve ports (m^3).
    pub dead_volume: f64,
    /// Effective bulk modulus of the oil (Pa).
    pub bulk_modulus: f64,
    /// Internal leakage across the piston (m^3/(s Pa)).
    pub internal_leakage: f64,
    /// External leakage of each chamber (m^3/(s Pa)).
    pub external_leakage: f64,
    /// Coulomb friction (N).
    pub coulomb_friction: f64,
    /// Break-away (static) friction (N), at least the Coulomb.
    pub static_friction: f64,
    /// Stribeck velocity (m/s).
    pub stribeck_velocity: f64,
    /// Viscous friction (N s/m).
    pub viscous_friction: f64,
    /// Velocity of the `tanh` smoothing of the Coulomb term (m/s).
    pub friction_smoothing: f64,
    /// Rate of the drive's force loop (Hz).
    pub drive_rate: f64,
    /// Proportional gain of the force loop (valve opening per N).
    pub force_kp: f64,
    /// Integral gain of the force loop (valve opening per N s).
    pub force_ki: f64,
    /// Flow feed-forward of the drive (0 = none, 1 = full).
    pub flow_feedforward: f64,
    /// Friction feed-forward of the force loop, fraction of the seals'
    /// Coulomb and Stribeck level (0 = none).
    pub friction_compensation: f64,
    /// Velocity of the `tanh` of the friction feed-forward (m/s).
    pub compensation_smoothing: f64,
    /// Fraction of the seals' viscous friction in the force loop (0 = none).
    pub viscous_compensation: f64,
    /// Lead of the flow feed-forward on the piston acceleration (s).
    pub feedforward_lead: f64,
    /// Sub-steps of the hydraulics per plant step.
    pub substeps: u32,
}

impl Default for HydraulicSection {
    fn default() -> Self {
        HydraulicSection::from_core(&HydraulicParams::default())
    }
}

impl HydraulicSection {
    /// The section of the core's parameters.
    pub fn from_core(p: &HydraulicParams) -> Self {
        HydraulicSection {
            supply_pressure: p.supply_pressure,
            tank_pressure: p.tank_pressure,
            rated_flow: p.rated_flow,
            rated_drop: p.rated_drop,
            valve_frequency: p.valve_frequency,
            valve_damping: p.valve_damping,
            underlap: p.underlap,
            laminar_pressure: p.laminar_pressure,
            bore: p.bore,
            rod: p.rod,
            stroke: p.stroke,
            retracted_length: p.retracted_length,
            dead_volume: p.dead_volume,
            bulk_modulus: p.bulk_modulus,
            internal_leakage: p.internal_leakage,
            external_leakage: p.external_leakage,
            coulomb_friction: p.coulomb_friction,
            static_friction: p.static_friction,
            stribeck_velocity: p.stribeck_velocity,
            viscous_friction: p.viscous_friction,
            friction_smoothing: p.friction_smoothing,
            drive_rate: p.drive_rate,
            force_kp: p.force_kp,
            force_ki: p.force_ki,
            flow_feedforward: p.flow_feedforward,
            friction_compensation: p.friction_compensation,
            compensation_smoothing: p.compensation_smoothing,
            viscous_compensation: p.viscous_compensation,
            feedforward_lead: p.feedforward_lead,
            substeps: p.substeps,
        }
    }

    /// The core's parameter struct.
    pub fn to_core(&self) -> HydraulicParams {
        HydraulicParams {
            supply_pressure: self.supply_pressure,
            tank_pressure: self.tank_pressure,
            rated_flow: self.rated_flow,
            rated_drop: self.rated_drop,
            valve_frequency: self.valve_frequency,
            valve_damping: self.valve_damping,
            underlap: self.underlap,
            laminar_pressure: self.laminar_pressure,
            bore: self.bore,
            rod: self.rod,
            stroke: self.stroke,
            retracted_length: self.retracted_length,
            dead_volume: self.dead_volume,
            bulk_modulus: self.bulk_modulus,
            internal_leakage: self.internal_leakage,
            external_leakage: self.external_leakage,
            coulomb_friction: self.coulomb_friction,
            static_friction: self.static_friction,
            stribeck_velocity: self.stribeck_velocity,
            viscous_friction: self.viscous_friction,
            friction_smoothing: self.friction_smoothing,
            drive_rate: self.drive_rate,
            force_kp: self.force_kp,
            force_ki: self.force_ki,
            flow_feedforward: self.flow_feedforward,
            friction_compensation: self.friction_compensation,
            compensation_smoothing: self.compensation_smoothing,
            viscous_compensation: self.viscous_compensation,
            feedforward_lead: self.feedforward_lead,
            substeps: self.substeps,
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::Params;
    use std::path::Path;

    fn parse(text: &str) -> crate::Result<Params> {
        Params::parse(text, Path::new("p.toml"))
    }

    #[test]
    fn hydraulic_model_and_payload_are_read_and_reach_the_core() {
        let p = parse(
            "[plant]\nmodel = \"hydraulic\"\n[hydraulic]\nsupply_pressure = 5.0e6\n\
             [payload]\nmass = 3.5\ncom = [0.0, 0.0, 0.31]\ninertia = [0.16, 0.16, 0.0044]\n",
        )
        .unwrap();
        let pp = p.plant_params();
        assert_eq!(pp.model, shoulder_plant::PlantModel::Hydraulic);
        assert_eq!(pp.hydraulic.supply_pressure, 5.0e6);
        assert_eq!(p.dynamics_params().payload.mass, 3.5);
        // The drive lag the supervision and the rate bound use is the
        // hydraulic loop's, not [plant] force_lag.
        assert_ne!(pp.effective_force_lag(), pp.force_lag);
        // Defaults: force source, the light arm; the printed file parses back.
        let d = Params::default();
        assert_eq!(
            d.plant_params().model,
            shoulder_plant::PlantModel::ForceSource
        );
        assert!(!d.dynamics_params().payload.is_none());
        assert_eq!(parse(&d.to_toml()).unwrap(), d);
    }

    #[test]
    fn the_default_payload_is_winters_light_arm() {
        // docs/design.md §2.2: the whole arm of a 70 kg, 1.75 m adult after
        // Dempster's data in Winter (2009), Table 4.1: mass 0.050 of body
        // mass; shoulder-to-wrist 0.332 of the height; centre of mass 0.530
        // of that length from the shoulder (taken at C1); radius of gyration
        // 0.368 of it about the centre of mass. Axial: a solid cylinder of
        // 0.05 m radius. Rounded as the docs quote them (0.01 m, 1e-3 and
        // 1e-4 kg m^2).
        let (body, height) = (70.0, 1.75);
        let mass = 0.050 * body;
        let length = 0.332 * height;
        let com = 0.530 * length;
        let transverse = mass * (0.368 * length) * (0.368 * length);
        let axial = 0.5 * mass * 0.05 * 0.05;
        let p = Params::default().dynamics_params().payload;
        assert!((p.mass - mass).abs() < 1e-12, "{}", p.mass);
        assert_eq!(p.com[0], 0.0);
        assert_eq!(p.com[1], 0.0);
        assert!((p.com[2] - com).abs() <= 0.005, "{} vs {com}", p.com[2]);
        for i in [0, 1] {
            assert!(
                (p.inertia[i] - transverse).abs() <= 5e-4,
                "{i}: {transverse}"
            );
        }
        assert!((p.inertia[2] - axial).abs() <= 5e-5, "{axial}");
        // The file without [payload] carries it; a section describes the
        // whole body: mass 0 (or an empty section) is none, a left-out key
        // is zero.
        let none = parse("[payload]\nmass = 0.0\n").unwrap();
        assert!(none.dynamics_params().payload.is_none());
        assert!(parse("[payload]\n")
            .unwrap()
            .dynamics_params()
            .payload
            .is_none());
        let point = parse("[payload]\nmass = 10.0\ncom = [0.0, 0.0, 0.3]\n").unwrap();
        let q = point.dynamics_params().payload;
        assert_eq!(
            (q.mass, q.com, q.inertia),
            (10.0, [0.0, 0.0, 0.3], [0.0; 3])
        );
        assert_eq!(
            parse("[geometry]\nlp = 0.25\n").unwrap().payload,
            Params::default().payload
        );
        assert!(none.dynamics::<f64>().is_ok() && point.dynamics::<f64>().is_ok());
    }

    #[test]
    fn the_sections_defaults_are_the_cores() {
        use super::HydraulicSection;
        use shoulder_plant::hydraulic::HydraulicParams;
        // The section restates no literal: its default is the core's.
        assert_eq!(
            HydraulicSection::default().to_core(),
            HydraulicParams::default()
        );
        // A changed value goes through both ways.
        let p = HydraulicParams {
            friction_compensation: 0.7,
            compensation_smoothing: 0.03,
            ..HydraulicParams::default()
        };
        assert_eq!(HydraulicSection::from_core(&p).to_core(), p);
    }

    #[test]
    fn bad_hydraulic_and_payload_values_are_one_line_errors() {
        for (text, want) in [
            ("[plant]\nmodel = \"valve\"\n", "model"),
            (
                "[plant]\nmodel = \"hydraulic\"\n[hydraulic]\nbore = 0.02\n",
                "force_limit",
            ),
            (
                "[plant]\nmodel = \"hydraulic\"\n[hydraulic]\nbulk_modulus = -1.0\n",
                "bulk_modulus",
            ),
            ("[payload]\nmass = -2.0\n", "payload"),
            (
                "[payload]\nmass = 1.0\ninertia = [0.1, 0.1, 0.5]\n",
                "triangle",
            ),
            ("[hydraulic]\nvalve = 1.0\n", "valve"),
            (
                "[plant]\nmodel = \"hydraulic\"\n[hydraulic]\nfriction_compensation = 1.5\n",
                "friction_compensation",
            ),
            (
                "[plant]\nmodel = \"hydraulic\"\n[hydraulic]\ncompensation_smoothing = 0.001\n",
                "compensation_smoothing",
            ),
        ] {
            let e = parse(text).unwrap_err().to_string();
            assert!(e.contains(want), "{text}: {e}");
            assert!(!e.contains('\n'), "{e}");
        }
    }
}
