//! Miswiring faults of the simulated shoulder (issue 14, `host bringup`):
//! the mistakes of a first assembly that a staged bring-up must catch
//! before the machine runs closed loop (docs/bringup.md).
//!
//! | fault | text | what the drives do |
//! |---|---|---|
//! | [`Miswire::LegsSwapped`] | `legs-swapped:I,J` | the setpoint of drive I moves leg J and the other way round (valve lines crossed); each drive still reads its own leg's sensors |
//! | [`Miswire::ForceInverted`] | `force-inverted:I` | drive I applies minus its setpoint |
//! | [`Miswire::LvdtOffset`] | `lvdt-offset:I:M` | leg I's length reads M metres too long |
//! | [`Miswire::LvdtScale`] | `lvdt-scale:I:S` | leg I's length change reads S times too large (about the length at power-on, where the LVDT was zeroed) |
//! | [`Miswire::NodesSwapped`] | `nodes-swapped:I,J` | the drive of leg I answers as node J and the other way round (node-id switches set wrong): setpoints and feedback of node I belong to leg J |
//! | [`Miswire::Stuck`] | `stuck:I` | drive I ignores its setpoints and keeps its local hold |
//!
//! The faults act in the setpoint path and in the sensor readings: a
//! drive's own hold law (before the master starts it, after it stops it)
//! still acts on its own leg, so a miswired machine stands still at power-on
//! as the bring-up expects. Legs and nodes are numbered 1..=4.

use crate::error::SimError;

/// One miswiring fault (legs numbered 1..=4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Miswire {
    /// The setpoints of two drives act on each other's legs.
    LegsSwapped(u8, u8),
    /// One drive applies the opposite of its setpoint.
    ForceInverted(u8),
    /// One leg's length reads this much too long (m).
    LvdtOffset(u8, f64),
    /// One leg's length change reads this many times too large.
    LvdtScale(u8, f64),
    /// Two drives answer to each other's node ids.
    NodesSwapped(u8, u8),
    /// One drive ignores its setpoints (keeps its local hold).
    Stuck(u8),
}

/// The miswiring faults of a simulated machine (at most four; none by
/// default: a correctly wired machine).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Miswiring {
    faults: [Option<Miswire>; 4],
}

fn leg(text: &str) -> Result<u8, String> {
    match text.trim().parse::<u8>() {
        Ok(n @ 1..=4) => Ok(n),
        _ => Err(format!("`{text}` is not a leg 1..=4")),
    }
}

fn pair(text: &str) -> Result<(u8, u8), String> {
    let (a, b) = text
        .split_once(',')
        .ok_or_else(|| format!("`{text}`: expected two legs I,J"))?;
    let (a, b) = (leg(a)?, leg(b)?);
    if a == b {
        return Err(format!("`{text}`: the two legs must differ"));
    }
    Ok((a, b))
}

fn number(text: &str, what: &str, range: std::ops::RangeInclusive<f64>) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && range.contains(&v) => Ok(v),
        _ => Err(format!(
            "`{text}` is not a {what} in [{}, {}]",
            range.start(),
            range.end()
        )),
    }
}

impl Miswire {
    /// Parses `legs-swapped:I,J`, `force-inverted:I`, `lvdt-offset:I:M`
    /// (|M| <= 0.05 m), `lvdt-scale:I:S` (0.5 <= S <= 2),
    /// `nodes-swapped:I,J`, `stuck:I`.
    pub fn parse(text: &str) -> Result<Miswire, SimError> {
        let err = |message: String| SimError::Argument {
            arg: "--miswire",
            message,
        };
        let (kind, rest) = text
            .split_once(':')
            .ok_or_else(|| err(format!("`{text}`: expected KIND:ARGS (docs/bringup.md)")))?;
        let with_value = |what, range| -> Result<(u8, f64), SimError> {
            let (l, v) = rest
                .split_once(':')
                .ok_or_else(|| err(format!("`{text}`: expected {kind}:LEG:{what}")))?;
            Ok((leg(l).map_err(err)?, number(v, what, range).map_err(err)?))
        };
        Ok(match kind {
            "legs-swapped" => {
                let (a, b) = pair(rest).map_err(err)?;
                Miswire::LegsSwapped(a, b)
            }
            "nodes-swapped" => {
                let (a, b) = pair(rest).map_err(err)?;
                Miswire::NodesSwapped(a, b)
            }
            "force-inverted" => Miswire::ForceInverted(leg(rest).map_err(err)?),
            "stuck" => Miswire::Stuck(leg(rest).map_err(err)?),
            "lvdt-offset" => {
                let (l, v) = with_value("offset (m)", -0.05..=0.05)?;
                Miswire::LvdtOffset(l, v)
            }
            "lvdt-scale" => {
                let (l, v) = with_value("scale", 0.5..=2.0)?;
                Miswire::LvdtScale(l, v)
            }
            _ => {
                return Err(err(format!(
                    "unknown miswiring `{kind}` (legs-swapped, force-inverted, lvdt-offset, \
                     lvdt-scale, nodes-swapped, stuck)"
                )))
            }
        })
    }
}

impl Miswiring {
    /// No fault.
    pub fn none() -> Self {
        Miswiring::default()
    }

    /// The faults given as text ([`Miswire::parse`]), at most four.
    pub fn parse<S: AsRef<str>>(texts: &[S]) -> Result<Miswiring, SimError> {
        if texts.len() > 4 {
            return Err(SimError::Argument {
                arg: "--miswire",
                message: "at most four miswiring faults".into(),
            });
        }
        let mut m = Miswiring::default();
        for (slot, t) in m.faults.iter_mut().zip(texts) {
            *slot = Some(Miswire::parse(t.as_ref())?);
        }
        Ok(m)
    }

    /// The faults.
    pub fn faults(&self) -> impl Iterator<Item = Miswire> + '_ {
        self.faults.iter().flatten().copied()
    }

    /// Whether there is no fault.
    pub fn is_none(&self) -> bool {
        self.faults().next().is_none()
    }

    /// The node id the drive of leg `i` (0-based) answers to.
    pub fn node_of(&self, i: usize) -> u8 {
        let me = i as u8 + 1;
        self.faults().fold(me, |n, f| match f {
            Miswire::NodesSwapped(a, b) if a == me => b,
            Miswire::NodesSwapped(a, b) if b == me => a,
            _ => n,
        })
    }

    /// Whether the drive of leg `i` (0-based) ignores its setpoints.
    pub fn stuck(&self, i: usize) -> bool {
        self.faults()
            .any(|f| matches!(f, Miswire::Stuck(l) if usize::from(l) == i + 1))
    }

    /// The forces the legs get from the drives' commands; `setpoint[i]`
    /// says whether drive `i` follows a setpoint this step (else its hold
    /// law, which acts on its own leg).
    pub fn apply_commands(&self, commands: &mut [f64; 4], setpoint: &[bool; 4]) {
        for f in self.faults() {
            match f {
                Miswire::ForceInverted(l) => {
                    let i = usize::from(l - 1);
                    if setpoint[i] {
                        commands[i] = -commands[i];
                    }
                }
                Miswire::LegsSwapped(a, b) => {
                    let (i, j) = (usize::from(a - 1), usize::from(b - 1));
                    if setpoint[i] && setpoint[j] {
                        commands.swap(i, j);
                    }
                }
                _ => {}
            }
        }
    }

    /// The lengths the LVDTs report for the true `lengths` (m); `zero` are
    /// the true lengths at power-on (where a scale error has no effect).
    pub fn apply_lengths(&self, lengths: &mut [f64; 4], zero: &[f64; 4]) {
        for f in self.faults() {
            match f {
                Miswire::LvdtOffset(l, m) => lengths[usize::from(l - 1)] += m,
                Miswire::LvdtScale(l, s) => {
                    let i = usize::from(l - 1);
                    lengths[i] = zero[i] + s * (lengths[i] - zero[i]);
                }
                _ => {}
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_every_kind_and_refuses_bad_text() {
        let m = Miswiring::parse(&[
            "legs-swapped:1,2",
            "force-inverted:3",
            "lvdt-offset:2:0.005",
            "lvdt-scale:4:1.1",
        ])
        .unwrap();
        let f: Vec<_> = m.faults().collect();
        assert_eq!(
            f,
            vec![
                Miswire::LegsSwapped(1, 2),
                Miswire::ForceInverted(3),
                Miswire::LvdtOffset(2, 0.005),
                Miswire::LvdtScale(4, 1.1)
            ]
        );
        assert_eq!(
            Miswire::parse("nodes-swapped:2,4").unwrap(),
            Miswire::NodesSwapped(2, 4)
        );
        assert_eq!(Miswire::parse("stuck:3").unwrap(), Miswire::Stuck(3));
        for bad in [
            "stuck:5",
            "stuck:0",
            "legs-swapped:1,1",
            "legs-swapped:1",
            "lvdt-offset:2",
            "lvdt-offset:2:nan",
            "lvdt-scale:4:0",
            "wrong:1",
            "stuck",
        ] {
            assert!(Miswire::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn nodes_commands_and_lengths() {
        let m = Miswiring::parse(&["nodes-swapped:1,3", "force-inverted:2", "legs-swapped:3,4"])
            .unwrap();
        assert_eq!(
            [m.node_of(0), m.node_of(1), m.node_of(2), m.node_of(3)],
            [3, 2, 1, 4]
        );
        let mut c = [1.0, 2.0, 3.0, 4.0];
        m.apply_commands(&mut c, &[true; 4]);
        assert_eq!(c, [1.0, -2.0, 4.0, 3.0]);
        // A drive that holds is not affected.
        let mut c = [1.0, 2.0, 3.0, 4.0];
        m.apply_commands(&mut c, &[true, false, false, true]);
        assert_eq!(c, [1.0, 2.0, 3.0, 4.0]);
        let m = Miswiring::parse(&["lvdt-offset:1:0.005", "lvdt-scale:2:1.1"]).unwrap();
        let mut l = [0.30, 0.31, 0.30, 0.30];
        m.apply_lengths(&mut l, &[0.29, 0.29, 0.29, 0.29]);
        assert!((l[0] - 0.305).abs() < 1e-12);
        assert!((l[1] - (0.29 + 1.1 * 0.02)).abs() < 1e-12);
        assert_eq!(&l[2..], &[0.30, 0.30]);
        assert!(Miswiring::parse(&["stuck:2"]).unwrap().stuck(1));
    }
}
