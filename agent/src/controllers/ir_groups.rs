//! Virtual proximity sensors made by grouping the nine IR sensors of the
//! Khepera III (sections 7.1.1 and 9.1.2).
//!
//! The sensors are in K-Team order (`shared/reference/khepera3.md`):
//! ds0 back-left, ds1 left 90, ds2 left 45, ds3 front-left, ds4 front-right,
//! ds5 right 45, ds6 right 90, ds7 back-right, ds8 back.
//!
//! Each virtual sensor is the mean of its members. The thesis says the
//! values are "averaged and normalized"; the mean of proximities that are
//! each in [0, 1] is already in [0, 1], so averaging is the normalisation.

use protocol::IR_SENSORS;

/// IR sensor indices (K-Team order) of the virtual sensors of figure 7.1:
/// the three front sensors on each side, the three back ones (ds0, ds7, ds8)
/// being disregarded. Used by brait2a and brait2b.
pub const SIDE_GROUPS: [[usize; 3]; 2] = [
    // left: left 90, left 45, front-left
    [1, 2, 3],
    // right: front-right, right 45, right 90
    [4, 5, 6],
];

/// IR sensor indices of the four virtual sensors of figure 7.4, in the order
/// the thesis lists them (front-left, front-right, back-left, back-right):
/// the eight side sensors averaged in pairs, the central back sensor (ds8)
/// discarded. Used by brait10 (the iv_1..iv_4 of equation 7.3) and flock26
/// (the i_1..i_4 of equations 9.8 and 9.9).
pub const QUADRANT_GROUPS: [[usize; 2]; 4] = [
    // front-left: left 45, front-left
    [2, 3],
    // front-right: front-right, right 45
    [4, 5],
    // back-left: back-left, left 90
    [0, 1],
    // back-right: right 90, back-right
    [6, 7],
];

fn mean_of(ir: &[f64; IR_SENSORS], members: &[usize]) -> f64 {
    members.iter().map(|&k| ir[k]).sum::<f64>() / members.len() as f64
}

/// Figure 7.1: the left and right virtual sensors `[i_l, i_r]` of equations
/// 7.1 and 7.2.
pub fn side_sensors(ir: &[f64; IR_SENSORS]) -> [f64; 2] {
    SIDE_GROUPS.map(|g| mean_of(ir, &g))
}

/// Figure 7.4: the four virtual sensors `[front-left, front-right,
/// back-left, back-right]`.
pub fn quadrant_sensors(ir: &[f64; IR_SENSORS]) -> [f64; 4] {
    QUADRANT_GROUPS.map(|g| mean_of(ir, &g))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sensor_but_the_back_one_is_in_exactly_one_quadrant() {
        let mut seen = [0; IR_SENSORS];
        for g in QUADRANT_GROUPS {
            for k in g {
                seen[k] += 1;
            }
        }
        assert_eq!(seen, [1, 1, 1, 1, 1, 1, 1, 1, 0]);
    }

    #[test]
    fn side_groups_drop_the_three_back_sensors() {
        let mut seen = [0; IR_SENSORS];
        for g in SIDE_GROUPS {
            for k in g {
                seen[k] += 1;
            }
        }
        assert_eq!(seen, [0, 1, 1, 1, 1, 1, 1, 0, 0]);
    }

    #[test]
    fn groups_average_their_members() {
        // ds0..ds8
        let ir = [0.1, 0.2, 0.3, 0.6, 0.9, 0.0, 0.3, 0.5, 1.0];
        let [l, r] = side_sensors(&ir);
        assert!((l - (0.2 + 0.3 + 0.6) / 3.0).abs() < 1e-12);
        assert!((r - (0.9 + 0.0 + 0.3) / 3.0).abs() < 1e-12);
        let q = quadrant_sensors(&ir);
        let expect = [0.45, 0.45, 0.15, 0.4];
        for (a, b) in q.iter().zip(expect) {
            assert!((a - b).abs() < 1e-12, "{q:?}");
        }
    }

    #[test]
    fn groups_are_mirror_images() {
        // A reading and its left-right mirror (ds k <-> ds 7-k, ds8 fixed)
        // swap left with right and front-left with front-right.
        let ir = [0.1, 0.2, 0.3, 0.6, 0.9, 0.0, 0.3, 0.5, 1.0];
        let mut mirrored = ir;
        for k in 0..8 {
            mirrored[k] = ir[7 - k];
        }
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
        let [l, r] = side_sensors(&ir);
        assert!(close(&side_sensors(&mirrored), &[r, l]));
        let [fl, fr, bl, br] = quadrant_sensors(&ir);
        assert!(close(&quadrant_sensors(&mirrored), &[fr, fl, br, bl]));
    }
}
