//! Contacts: robots never pass through walls, obstacles or each other.
//!
//! Robots move one at a time, each sub-step. A robot's desired body position
//! is projected out of everything it penetrates (see `resolve`), treating
//! walls, obstacles and the other robots as immovable. Projection removes only the part of the motion that
//! goes into a surface, so a robot driving into a wall head-on stops, and
//! one driving into it at an angle slides along it, as a real one whose
//! wheels slip on the floor; nothing bounces. The heading is the one the
//! wheels give: contacts exert no torque.
//!
//! If the sweeps cannot separate the robot (it is wedged), it stays where
//! it was. Since every robot only ever moves to a position that overlaps
//! nothing, and the previous position of a robot overlaps nothing either,
//! no robot is ever inside anything: the invariant holds by induction.

use crate::geometry::{Penetration, Shape, disc_penetration};
use crate::robot::BODY_RADIUS;

/// Overlap below this depth, metres, is contact, not penetration: pushing
/// out leaves bodies exactly touching, up to rounding.
pub const TOLERANCE: f64 = 1e-9;

/// Projection sweeps before a robot is declared wedged.
pub const MAX_SWEEPS: usize = 8;

/// Another robot's body, as an obstacle.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Body {
    pub robot: usize,
    pub centre: [f64; 2],
}

/// Result of resolving one robot's move.
#[derive(Clone, Debug, Default)]
pub(crate) struct Outcome {
    /// Where the body goes, or `None` when it must stay where it was.
    pub centre: Option<[f64; 2]>,
    /// Whether the move was obstructed.
    pub contact: bool,
    /// The robots it pushed against.
    pub touched: Vec<usize>,
}

/// Constraints closer than this, metres, are considered by each sweep even
/// when not yet penetrated, so that a push out of one thing does not go
/// into another the robot is touching. More than any push of a sub-step.
pub const CONTACT_MARGIN: f64 = 0.02;

/// Constraints considered per sweep besides the deepest.
const MAX_NEAR: usize = 16;

/// Projects a robot body desired at `centre` out of `statics` and `others`.
///
/// Each sweep takes the deepest penetration and pushes the body straight out
/// of it, unless that push would go into something else it touches (or
/// nearly touches); then it moves to the point that clears both, the exact
/// solution of the two linearised constraints. Pushing out of one shape at a
/// time (Gauss-Seidel) zig-zags without end in the V between a wall and a
/// nearby cylinder; this converges in two or three sweeps.
pub(crate) fn resolve<'a>(
    centre: [f64; 2],
    statics: impl Iterator<Item = &'a Shape> + Clone,
    others: impl Iterator<Item = Body> + Clone,
) -> Outcome {
    // A move that touches nothing (the world sends none: it keeps them
    // without the solver) leaves the first sweep below with no penetration
    // deeper than the tolerance, and the centre as it is.
    let mut out = Outcome { centre: None, contact: false, touched: Vec::new() };
    let mut c = centre;
    let mut near = [Penetration { normal: [0.0; 2], depth: 0.0 }; MAX_NEAR];
    for _ in 0..=MAX_SWEEPS {
        let mut count = 0;
        let mut deepest: Option<Penetration> = None;
        let mut keep = |p: Penetration| {
            if deepest.is_none_or(|d| p.depth > d.depth) {
                deepest = Some(p);
            }
            if count < MAX_NEAR {
                near[count] = p;
                count += 1;
            }
        };
        for s in statics.clone() {
            if let Some(p) = s.penetration(c, BODY_RADIUS, -CONTACT_MARGIN) {
                keep(p);
            }
        }
        for b in others.clone() {
            if let Some(p) = disc_penetration(c, BODY_RADIUS, b.centre, BODY_RADIUS, -CONTACT_MARGIN) {
                if p.depth > TOLERANCE && !out.touched.contains(&b.robot) {
                    out.touched.push(b.robot);
                }
                keep(p);
            }
        }
        let Some(a) = deepest.filter(|d| d.depth > TOLERANCE) else {
            out.centre = Some(c);
            return out;
        };
        out.contact = true;
        let mut delta = scaled(a);
        // The constraint this push violates most, if any.
        let worst = near[..count]
            .iter()
            .map(|p| (dot(p.normal, delta) - p.depth, p))
            .filter(|(slack, _)| *slack < -TOLERANCE)
            .min_by(|x, y| x.0.total_cmp(&y.0));
        if let Some((_, &b)) = worst {
            delta = clear_both(a, b);
        }
        c[0] += delta[0];
        c[1] += delta[1];
    }
    // Still penetrating after every sweep: wedged.
    out
}

fn scaled(p: Penetration) -> [f64; 2] {
    [p.normal[0] * p.depth, p.normal[1] * p.depth]
}

fn dot(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// The smallest displacement d with `n_a . d >= depth_a` and
/// `n_b . d >= depth_b`.
fn clear_both(a: Penetration, b: Penetration) -> [f64; 2] {
    let (da, db) = (scaled(a), scaled(b));
    if dot(b.normal, da) >= b.depth {
        return da;
    }
    if dot(a.normal, db) >= a.depth {
        return db;
    }
    // Both active: solve n_a . d = depth_a, n_b . d = depth_b.
    let det = a.normal[0] * b.normal[1] - a.normal[1] * b.normal[0];
    if det.abs() < 1e-9 {
        // Parallel normals that neither push satisfies: opposite walls
        // closer than the robot is wide. Push both; the robot is wedged
        // and the sweeps will not converge.
        return [da[0] + db[0], da[1] + db[1]];
    }
    [(a.depth * b.normal[1] - b.depth * a.normal[1]) / det, (b.depth * a.normal[0] - a.depth * b.normal[0]) / det]
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn shape() -> impl Strategy<Value = Shape> {
        prop_oneof![
            (-0.3f64..0.3, -0.3f64..0.3, 0.005f64..0.15).prop_map(|(x, y, r)| Shape::circle([x, y], r)),
            (-0.3f64..0.3, -0.3f64..0.3, 0.005f64..0.5, 0.005f64..0.1, -3.2f64..3.2)
                .prop_map(|(x, y, w, h, a)| Shape::rectangle([x, y], [w, h], a)),
        ]
    }

    proptest! {
        #[test]
        fn resolved_positions_overlap_nothing(
            shapes in prop::collection::vec(shape(), 1..6),
            robots in prop::collection::vec((-0.3f64..0.3, -0.3f64..0.3), 0..4),
            start in (-0.3f64..0.3, -0.3f64..0.3),
            step in (-0.006f64..0.006, -0.006f64..0.006),
        ) {
            let start = [start.0, start.1];
            let bodies: Vec<Body> = robots.iter().enumerate()
                .map(|(robot, &(x, y))| Body { robot, centre: [x, y] })
                .collect();
            let clear = |c: [f64; 2]| {
                shapes.iter().all(|s| s.penetration(c, BODY_RADIUS, TOLERANCE).is_none())
                    && bodies.iter().all(|b| disc_penetration(c, BODY_RADIUS, b.centre, BODY_RADIUS, TOLERANCE).is_none())
            };
            prop_assume!(clear(start));
            let desired = [start[0] + step.0, start[1] + step.1];
            let o = resolve(desired, shapes.iter(), bodies.iter().copied());
            if let Some(c) = o.centre {
                prop_assert!(clear(c), "resolved to an overlapping {:?}", c);
                if clear(desired) {
                    prop_assert_eq!(c, desired);
                }
            }
            prop_assert_eq!(o.contact, !clear(desired));
        }
    }

    #[test]
    fn a_corner_pushes_out_on_both_axes() {
        let walls = [Shape::wall([0.5, -1.0], [0.5, 1.0], 0.02), Shape::wall([-1.0, 0.5], [1.0, 0.5], 0.02)];
        // Desired 1 cm into both walls of the corner (inner faces at 0.49).
        let o = resolve([0.49 - BODY_RADIUS + 0.01, 0.49 - BODY_RADIUS + 0.01], walls.iter(), std::iter::empty());
        let c = o.centre.unwrap();
        assert!(o.contact);
        assert!((c[0] - (0.49 - BODY_RADIUS)).abs() < 1e-12 && (c[1] - (0.49 - BODY_RADIUS)).abs() < 1e-12, "{c:?}");
    }

    #[test]
    fn the_v_between_a_wall_and_a_cylinder_is_resolved() {
        // A 2 cm cylinder 11.9 cm from a wall: the robot cannot pass between
        // them; pushed into the V, it must come out touching, and clear of,
        // both (one push at a time never gets there).
        let shapes = [Shape::wall([-1.0, -1.01], [1.0, -1.01], 0.02), Shape::circle([0.5, -0.871], 0.01)];
        let desired = [0.473, -0.936];
        let o = resolve(desired, shapes.iter(), std::iter::empty());
        let c = o.centre.expect("a clear position exists");
        assert!(o.contact);
        for s in &shapes {
            let d = s.distance_to(c);
            assert!((BODY_RADIUS - TOLERANCE..BODY_RADIUS + 1e-3).contains(&d), "{d}");
        }
        assert!((c[0] - desired[0]).hypot(c[1] - desired[1]) < 0.02);
    }

    #[test]
    fn a_wedged_robot_stays_put() {
        // Two robots 1.5 robot radii apart on either side: no room at all.
        let others = [Body { robot: 1, centre: [-0.1, 0.0] }, Body { robot: 2, centre: [0.1, 0.0] }];
        let o = resolve([0.0, 0.0], std::iter::empty(), others.iter().copied());
        assert!(o.centre.is_none() && o.contact);
        assert_eq!(o.touched, vec![1, 2]);
    }

    #[test]
    fn free_moves_are_untouched() {
        let cyl = [Shape::circle([1.0, 1.0], 0.05)];
        let o = resolve([0.0, 0.0], cyl.iter(), std::iter::empty());
        assert_eq!(o.centre, Some([0.0, 0.0]));
        assert!(!o.contact && o.touched.is_empty());
    }
}
