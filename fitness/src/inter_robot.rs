//! The inter-robot fitness of a pair of robots as a function of the distance
//! between their centres: figure 9.1 (first flocking iteration) and figure
//! 9.10 (second iteration). The compactness factors average it over pairs.

/// Figure 9.1: distance (m) at and beyond which the first iteration's
/// inter-robot fitness is zero.
pub const ATTRACTION_RANGE: f64 = 0.7;

/// Figure 9.10: distance (m) below which robots are too close ("slightly
/// larger than the robots' diameter").
pub const TOO_CLOSE: f64 = 0.2;
/// Figure 9.10: the desired inter-robot distance (m), where fitness is 1.
pub const DESIRED_DISTANCE: f64 = 0.4;
/// Figure 9.10: distance (m) beyond which robots are too far apart.
pub const TOO_FAR: f64 = 0.6;

/// Which inter-robot fitness curve a compactness factor uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InterRobot {
    /// Figure 9.1: "maximum at 0 m, and [...] zero when the robots are
    /// further apart than 0.7 m". Only the end points are given in the text;
    /// the curve between them is taken as a straight line, `1 - d / 0.7`.
    Attraction,
    /// Figure 9.10: triangular, 0 below 0.2 m, rising linearly to 1 at 0.4 m,
    /// falling linearly to 0 at 0.6 m and 0 beyond.
    Triangular,
}

impl InterRobot {
    /// The fitness of a pair at `distance` metres, in [0, 1]. A NaN distance
    /// (no measurement) scores 0.
    pub fn fitness(self, distance: f64) -> f64 {
        if distance.is_nan() {
            return 0.0;
        }
        let d = distance.max(0.0);
        let f = match self {
            InterRobot::Attraction => 1.0 - d / ATTRACTION_RANGE,
            InterRobot::Triangular => {
                if d <= DESIRED_DISTANCE {
                    (d - TOO_CLOSE) / (DESIRED_DISTANCE - TOO_CLOSE)
                } else {
                    (TOO_FAR - d) / (TOO_FAR - DESIRED_DISTANCE)
                }
            }
        };
        f.clamp(0.0, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn attraction_is_one_at_contact_and_zero_past_range() {
        let f = |d| InterRobot::Attraction.fitness(d);
        assert_eq!(f(0.0), 1.0);
        assert!(close(f(0.35), 0.5));
        assert!(close(f(0.07), 0.9));
        assert_eq!(f(0.7), 0.0);
        assert_eq!(f(3.0), 0.0);
        assert_eq!(f(f64::NAN), 0.0);
    }

    #[test]
    fn triangular_peaks_at_the_desired_distance() {
        let f = |d| InterRobot::Triangular.fitness(d);
        assert_eq!(f(0.0), 0.0);
        assert_eq!(f(0.12), 0.0);
        assert!(close(f(0.2), 0.0));
        assert!(close(f(0.3), 0.5));
        assert_eq!(f(0.4), 1.0);
        assert!(close(f(0.45), 0.75));
        assert!(close(f(0.6), 0.0));
        assert_eq!(f(1.0), 0.0);
    }
}
