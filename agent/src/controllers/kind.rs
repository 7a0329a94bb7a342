//! [`ControllerKind`]: the names of the learnable controllers, their
//! parameter counts, and the one place a parameter vector becomes a
//! controller.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::Controller;
use super::ann::{Ann20, Ann24};
use super::braitenberg::{Brait2a, Brait2b, Brait10, Brait20};
use super::discrete::DiscreteBrait20;
use super::flocking::{Flock26, Flock50};
use super::potential_field::PotentialField;
use super::qpolicy::{QNetworkGreedy, QTableGreedy};

/// A learnable controller architecture of the thesis, named as the thesis
/// names it (table 7.1, chapters 8 and 9). Configuration files and the CLI
/// use the kebab-case names ("brait2a", "ann24", "brait20-dd", "flock50").
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Equation 7.1: two side sensors, fixed full-speed bias, 2 parameters.
    Brait2a,
    /// Equation 7.2: two side sensors, shared bias and weight, 2 parameters.
    Brait2b,
    /// Equation 7.3: four paired sensors (figure 7.4), 10 parameters.
    Brait10,
    /// Equation 7.4 / 8.4: all nine sensors, linear, 20 parameters (the CC
    /// controller of chapter 8).
    Brait20,
    /// Section 8.2.1, DD: brait20 with binary sensors and 5 speed levels.
    Brait20Dd,
    /// Section 8.2.1, CD: brait20 with 3 speed levels.
    Brait20Cd,
    /// DD with the other reading of section 8.2.1's threshold: 0.5 of the
    /// raw response's range rather than of the distance range, an obstacle
    /// from 2.2 cm ([`RAW_HALF_THRESHOLD`](super::discrete::RAW_HALF_THRESHOLD)).
    Brait20DdRaw,
    /// DD with the threshold at 10 cm, the sensors' whole range (the
    /// parenthesis of section 8.2.1 read as the half itself): anything
    /// sensed is an obstacle.
    #[serde(rename = "brait20-dd-10cm")]
    Brait20Dd10cm,
    /// Equation 7.6: two sigmoid units, 20 parameters.
    Ann20,
    /// Equations 4.5 / 7.7: two recurrent sigmoid units, 24 parameters.
    Ann24,
    /// Equations 9.8-9.9: IR quadrants and range-and-bearing sectors, 26
    /// parameters.
    Flock26,
    /// Section 9.3.1: sectors and mean heading, four hidden units, recurrent
    /// outputs, 50 parameters.
    Flock50,
    /// Section 11.5: the potential field baseline; its 3 gains are set by
    /// hand (`learning.params`), not learnt.
    PotentialField,
    /// Section 8.2.2, first approach: the greedy policy of a Q-table
    /// (512 binary states x 25 actions, 12800 parameters), what
    /// `learner = "q-table"` learns.
    QTable,
    /// Section 8.2.2, second approach: the greedy policy of a Q-network
    /// (9-18-9 sigmoid units, 351 weights), what `learner = "q-network"`
    /// learns.
    QNetwork,
}

/// Why a controller could not be built.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum ControllerError {
    /// The name matches no [`ControllerKind`].
    #[error("unknown controller '{name}' (valid: {valid})")]
    UnknownKind { name: String, valid: String },
    /// The parameter vector does not have the architecture's dimension.
    #[error("controller '{kind}' takes {expected} parameters, given {given}")]
    WrongParamCount { kind: ControllerKind, expected: usize, given: usize },
    /// A parameter is NaN or infinite: such a controller would command
    /// undefined speeds.
    #[error("parameter {index} of controller '{kind}' is not finite ({value})")]
    NonFiniteParam { kind: ControllerKind, index: usize, value: f64 },
}

impl ControllerKind {
    /// Every kind, in the order of the thesis' chapters.
    pub const ALL: [ControllerKind; 15] = [
        ControllerKind::Brait2a,
        ControllerKind::Brait2b,
        ControllerKind::Brait10,
        ControllerKind::Brait20,
        ControllerKind::Brait20Dd,
        ControllerKind::Brait20Cd,
        ControllerKind::Brait20DdRaw,
        ControllerKind::Brait20Dd10cm,
        ControllerKind::Ann20,
        ControllerKind::Ann24,
        ControllerKind::Flock26,
        ControllerKind::Flock50,
        ControllerKind::PotentialField,
        ControllerKind::QTable,
        ControllerKind::QNetwork,
    ];

    /// The name used in configuration files (the serde name).
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Brait2a => "brait2a",
            ControllerKind::Brait2b => "brait2b",
            ControllerKind::Brait10 => "brait10",
            ControllerKind::Brait20 => "brait20",
            ControllerKind::Brait20Dd => "brait20-dd",
            ControllerKind::Brait20Cd => "brait20-cd",
            ControllerKind::Brait20DdRaw => "brait20-dd-raw",
            ControllerKind::Brait20Dd10cm => "brait20-dd-10cm",
            ControllerKind::Ann20 => "ann20",
            ControllerKind::Ann24 => "ann24",
            ControllerKind::Flock26 => "flock26",
            ControllerKind::Flock50 => "flock50",
            ControllerKind::PotentialField => "potential-field",
            ControllerKind::QTable => "q-table",
            ControllerKind::QNetwork => "q-network",
        }
    }

    /// Number of learnable parameters: the dimension D of the search space.
    pub fn param_count(self) -> usize {
        match self {
            ControllerKind::Brait2a => Brait2a::PARAMS,
            ControllerKind::Brait2b => Brait2b::PARAMS,
            ControllerKind::Brait10 => Brait10::PARAMS,
            ControllerKind::Brait20 => Brait20::PARAMS,
            ControllerKind::Brait20Dd
            | ControllerKind::Brait20Cd
            | ControllerKind::Brait20DdRaw
            | ControllerKind::Brait20Dd10cm => DiscreteBrait20::PARAMS,
            ControllerKind::Ann20 => Ann20::PARAMS,
            ControllerKind::Ann24 => Ann24::PARAMS,
            ControllerKind::Flock26 => Flock26::PARAMS,
            ControllerKind::Flock50 => Flock50::PARAMS,
            ControllerKind::PotentialField => PotentialField::PARAMS,
            ControllerKind::QTable => crate::qlearn::TABLE_PARAMS,
            ControllerKind::QNetwork => crate::qlearn::NETWORK_PARAMS,
        }
    }

    /// Whether the parameters are learnt. A kind that is not learnt
    /// (the potential field) is evaluated with set parameters: a study runs
    /// it without learning, and [`default_params`](Self::default_params)
    /// are its hand-tuned ones.
    pub fn learnable(self) -> bool {
        self != ControllerKind::PotentialField
    }

    /// The set parameters of a kind that is not learnt.
    pub fn default_params(self) -> Option<Vec<f64>> {
        match self {
            ControllerKind::PotentialField => Some(PotentialField::TUNED.to_vec()),
            _ => None,
        }
    }

    /// Builds the controller with the given parameters (in the order of the
    /// thesis' equations, `w0` first), in its reset state. Rejects a vector
    /// of the wrong length or with a non-finite entry.
    pub fn build(&self, params: &[f64]) -> Result<Box<dyn Controller>, ControllerError> {
        let kind = *self;
        let expected = kind.param_count();
        if params.len() != expected {
            return Err(ControllerError::WrongParamCount { kind, expected, given: params.len() });
        }
        if let Some((index, &value)) = params.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(ControllerError::NonFiniteParam { kind, index, value });
        }
        fn arr<const N: usize>(p: &[f64]) -> [f64; N] {
            p.try_into().expect("length checked against param_count")
        }
        Ok(match kind {
            ControllerKind::Brait2a => Box::new(Brait2a::new(arr(params))),
            ControllerKind::Brait2b => Box::new(Brait2b::new(arr(params))),
            ControllerKind::Brait10 => Box::new(Brait10::new(arr(params))),
            ControllerKind::Brait20 => Box::new(Brait20::new(arr(params))),
            ControllerKind::Brait20Dd => Box::new(DiscreteBrait20::dd(arr(params))),
            ControllerKind::Brait20Cd => Box::new(DiscreteBrait20::cd(arr(params))),
            ControllerKind::Brait20DdRaw => {
                Box::new(DiscreteBrait20::dd_at(arr(params), super::discrete::RAW_HALF_THRESHOLD))
            }
            ControllerKind::Brait20Dd10cm => {
                Box::new(DiscreteBrait20::dd_at(arr(params), super::discrete::ANY_READING_THRESHOLD))
            }
            ControllerKind::Ann20 => Box::new(Ann20::new(arr(params))),
            ControllerKind::Ann24 => Box::new(Ann24::new(arr(params))),
            ControllerKind::Flock26 => Box::new(Flock26::new(arr(params))),
            ControllerKind::Flock50 => Box::new(Flock50::new(arr(params))),
            ControllerKind::PotentialField => Box::new(PotentialField::new(arr(params))),
            ControllerKind::QTable => {
                Box::new(QTableGreedy { table: crate::qlearn::QTable::from_params(params).expect("length checked") })
            }
            ControllerKind::QNetwork => Box::new(QNetworkGreedy {
                network: crate::qlearn::QNetwork::from_params(params).expect("length checked"),
            }),
        })
    }

    /// The parameters robot `robot` runs out of `params`: all of them, or,
    /// when `params` holds several whole parameter vectors one after the
    /// other, the `robot`-th (modulo their number). A Q-learning run with
    /// several robots hands over such a team: each robot learnt its own
    /// policy, and its final evaluation runs each robot's own. A length
    /// that is not a whole multiple is returned as it is, for
    /// [`build`](Self::build) to refuse.
    pub fn robot_params(self, params: &[f64], robot: usize) -> &[f64] {
        let n = self.param_count();
        if n == 0 || params.len() <= n || !params.len().is_multiple_of(n) {
            return params;
        }
        let k = robot % (params.len() / n);
        &params[k * n..(k + 1) * n]
    }

    /// Builds robot `robot`'s controller out of `params` (see
    /// [`robot_params`](Self::robot_params)).
    pub fn build_for(&self, params: &[f64], robot: usize) -> Result<Box<dyn Controller>, ControllerError> {
        self.build(self.robot_params(params, robot))
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ControllerKind {
    type Err = ControllerError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        ControllerKind::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| ControllerError::UnknownKind {
            name: s.to_string(),
            valid: ControllerKind::ALL.map(ControllerKind::name).join(", "),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use protocol::{Pose, RabObservation, SensorReading};
    use serde::de::IntoDeserializer;
    use serde::de::value::{Error as DeError, StrDeserializer};

    #[test]
    fn parameter_counts_match_the_thesis() {
        // Table 7.1, section 8.2.1, equations 9.8-9.9, section 9.3.1.
        let expected = [
            ("brait2a", 2),
            ("brait2b", 2),
            ("brait10", 10),
            ("brait20", 20),
            ("brait20-dd", 20),
            ("brait20-cd", 20),
            ("brait20-dd-raw", 20),
            ("brait20-dd-10cm", 20),
            ("ann20", 20),
            ("ann24", 24),
            ("flock26", 26),
            ("flock50", 50),
            ("potential-field", 3),
            ("q-table", 12800),
            ("q-network", 351),
        ];
        assert_eq!(expected.len(), ControllerKind::ALL.len());
        for (name, count) in expected {
            let kind: ControllerKind = name.parse().unwrap();
            assert_eq!(kind.param_count(), count, "{name}");
            let built = kind.build(&vec![0.1; count]).unwrap();
            assert_eq!(built.param_count(), count, "{name}");
        }
    }

    #[test]
    fn names_round_trip_and_match_serde() {
        for kind in ControllerKind::ALL {
            assert_eq!(kind.to_string().parse::<ControllerKind>().unwrap(), kind);
            let de: StrDeserializer<'_, DeError> = kind.name().into_deserializer();
            assert_eq!(ControllerKind::deserialize(de).unwrap(), kind, "serde name of {kind:?}");
        }
    }

    #[test]
    fn unknown_name_lists_valid_ones() {
        let err = "ann25".parse::<ControllerKind>().unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with("unknown controller 'ann25'"), "{msg}");
        for kind in ControllerKind::ALL {
            assert!(msg.contains(kind.name()), "{msg}");
        }
        assert!(!msg.ends_with('.'));
    }

    #[test]
    fn wrong_parameter_count_names_both_counts() {
        let err = ControllerKind::Ann24.build(&[0.0; 23]).err().unwrap();
        assert_eq!(err, ControllerError::WrongParamCount { kind: ControllerKind::Ann24, expected: 24, given: 23 });
        assert_eq!(err.to_string(), "controller 'ann24' takes 24 parameters, given 23");
        assert!(ControllerKind::Flock50.build(&[]).is_err());
        let err = ControllerKind::Brait2a.build(&[0.0, f64::NAN]).err().unwrap();
        assert_eq!(err.to_string(), "parameter 1 of controller 'brait2a' is not finite (NaN)");
    }

    #[test]
    fn built_controllers_stay_in_range_on_extreme_weights() {
        let reading = SensorReading {
            robot: 0,
            round: 0,
            step: 0,
            ir: [1.0, 0.5, 0.0, 1.0, 0.2, 0.9, 0.0, 1.0, 0.3],
            wheel_travel: [0.0; 2],
            odometry: Pose::default(),
            rab: vec![RabObservation { robot: 1, range: 0.2, bearing: 1.0, relative_heading: Some(-2.0) }],
        };
        for kind in ControllerKind::ALL {
            for w in [1e300, -1e300, 37.0, -0.5] {
                let mut c = kind.build(&vec![w; kind.param_count()]).unwrap();
                for _ in 0..3 {
                    let s = c.step(&reading);
                    assert!((-1.0..=1.0).contains(&s.left) && (-1.0..=1.0).contains(&s.right), "{kind} {w}: {s:?}");
                }
            }
        }
    }

    fn arb_reading() -> impl proptest::strategy::Strategy<Value = SensorReading> {
        use proptest::prelude::*;
        use std::f64::consts::PI;
        let rab = (0u16..6, 0.0..3.3, -PI..PI, proptest::option::of(-PI..PI)).prop_map(
            |(robot, range, bearing, relative_heading)| RabObservation { robot, range, bearing, relative_heading },
        );
        (proptest::array::uniform9(0.0..=1.0f64), proptest::collection::vec(rab, 0..5)).prop_map(|(ir, rab)| {
            SensorReading { robot: 0, round: 0, step: 0, ir, wheel_travel: [0.0; 2], odometry: Pose::default(), rab }
        })
    }

    proptest::proptest! {
        /// Any finite weights on any readings give speeds in [-1, 1]; after
        /// `reset` a controller answers a sequence of readings exactly as a
        /// freshly built one does (its memory is fully cleared).
        #[test]
        fn speeds_in_range_and_reset_restores_the_initial_state(
            kind_index in 0..ControllerKind::ALL.len(),
            weights in proptest::collection::vec(-50.0..50.0f64, 351),
            readings in proptest::collection::vec(arb_reading(), 1..8),
        ) {
            let kind = ControllerKind::ALL[kind_index];
            // The q-table's 12800 parameters repeat the drawn ones.
            let params: Vec<f64> = weights.iter().copied().cycle().take(kind.param_count()).collect();
            let params = &params[..];
            let mut used = kind.build(params).unwrap();
            let first: Vec<_> = readings.iter().map(|r| used.step(r)).collect();
            for s in &first {
                proptest::prop_assert!((-1.0..=1.0).contains(&s.left) && (-1.0..=1.0).contains(&s.right), "{kind}: {s:?}");
            }
            used.reset();
            let mut fresh = kind.build(params).unwrap();
            for r in &readings {
                proptest::prop_assert_eq!(used.step(r), fresh.step(r));
            }
        }
    }
}
