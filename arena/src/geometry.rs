//! The fixed shapes of a world (cylinders, and walls and rectangles as
//! oriented boxes) and the two questions asked of them: where does a ray hit
//! (parry2d's per-shape ray casts), and how deep does a disc penetrate
//! (closed form, used by the contact solver and by placement).

use parry2d::math::{Point, Vector};
use parry2d::query::{Ray, RayCast};
use parry2d::shape::{Ball, Cuboid};

/// An axis-aligned bounding box: min x, min y, max x, max y.
pub type Aabb = [f64; 4];

/// A fixed obstacle: a cylinder, or a box (walls and rectangles).
#[derive(Clone, Debug)]
pub(crate) enum Shape {
    Circle { centre: [f64; 2], ball: Ball },
    Box { centre: [f64; 2], cos: f64, sin: f64, cuboid: Cuboid },
}

/// How a disc penetrates a shape: push the disc `depth` metres along the
/// unit `normal` to separate them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Penetration {
    pub normal: [f64; 2],
    pub depth: f64,
}

impl Shape {
    pub fn circle(centre: [f64; 2], radius: f64) -> Shape {
        Shape::Circle { centre, ball: Ball::new(radius) }
    }

    /// A box of half extents `half` centred on `centre`, rotated by `angle`.
    pub fn rectangle(centre: [f64; 2], half: [f64; 2], angle: f64) -> Shape {
        let (sin, cos) = angle.sin_cos();
        Shape::Box { centre, cos, sin, cuboid: Cuboid::new(Vector::new(half[0], half[1])) }
    }

    /// A wall of `thickness` from `a` to `b` (a box whose long axis is the
    /// segment; its ends are flush with `a` and `b`).
    pub fn wall(a: [f64; 2], b: [f64; 2], thickness: f64) -> Shape {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let length = dx.hypot(dy);
        let centre = [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])];
        Shape::rectangle(centre, [0.5 * length, 0.5 * thickness], dy.atan2(dx))
    }

    pub fn centre(&self) -> [f64; 2] {
        match self {
            Shape::Circle { centre, .. } | Shape::Box { centre, .. } => *centre,
        }
    }

    /// Radius of a circle around [`centre`](Self::centre) containing the shape.
    pub fn bounding_radius(&self) -> f64 {
        match self {
            Shape::Circle { ball, .. } => ball.radius,
            Shape::Box { cuboid, .. } => cuboid.half_extents.norm(),
        }
    }

    pub fn aabb(&self) -> Aabb {
        let [x, y] = self.centre();
        let (hx, hy) = match self {
            Shape::Circle { ball, .. } => (ball.radius, ball.radius),
            Shape::Box { cos, sin, cuboid, .. } => {
                let h = cuboid.half_extents;
                (cos.abs() * h.x + sin.abs() * h.y, sin.abs() * h.x + cos.abs() * h.y)
            }
        };
        [x - hx, y - hy, x + hx, y + hy]
    }

    /// Area of the shape's footprint, m^2.
    pub fn area(&self) -> f64 {
        match self {
            Shape::Circle { ball, .. } => std::f64::consts::PI * ball.radius * ball.radius,
            Shape::Box { cuboid, .. } => 4.0 * cuboid.half_extents.x * cuboid.half_extents.y,
        }
    }

    /// Distance from `p` to the shape, 0 inside it.
    pub fn distance_to(&self, p: [f64; 2]) -> f64 {
        match self {
            Shape::Circle { centre, ball } => (norm(p[0] - centre[0], p[1] - centre[1]) - ball.radius).max(0.0),
            Shape::Box { centre, cos, sin, cuboid } => {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let (px, py) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                let h = cuboid.half_extents;
                norm((px.abs() - h.x).max(0.0), (py.abs() - h.y).max(0.0))
            }
        }
    }

    /// Distance along the unit direction `dir` from `origin` to the shape's
    /// surface, if it is at most `max`. 0 when `origin` is inside the shape
    /// (a sensor pressed into an obstacle touches it).
    pub fn cast_ray(&self, origin: [f64; 2], dir: [f64; 2], max: f64) -> Option<f64> {
        match self {
            Shape::Circle { centre, ball } => {
                let ray =
                    Ray::new(Point::new(origin[0] - centre[0], origin[1] - centre[1]), Vector::new(dir[0], dir[1]));
                ball.cast_local_ray(&ray, max, true)
            }
            Shape::Box { centre, cos, sin, cuboid } => {
                let (dx, dy) = (origin[0] - centre[0], origin[1] - centre[1]);
                let ray = Ray::new(
                    Point::new(cos * dx + sin * dy, -sin * dx + cos * dy),
                    Vector::new(cos * dir[0] + sin * dir[1], -sin * dir[0] + cos * dir[1]),
                );
                cuboid.cast_local_ray(&ray, max, true)
            }
        }
    }

    /// How a disc of `radius` centred at `c` penetrates the shape, or `None`
    /// when they do not overlap by more than `tolerance`.
    pub fn penetration(&self, c: [f64; 2], radius: f64, tolerance: f64) -> Option<Penetration> {
        match self {
            Shape::Circle { centre, ball } => disc_penetration(c, radius, *centre, ball.radius, tolerance),
            Shape::Box { centre, cos, sin, cuboid } => {
                let (dx, dy) = (c[0] - centre[0], c[1] - centre[1]);
                let (px, py) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                let h = cuboid.half_extents;
                let (qx, qy) = (px.clamp(-h.x, h.x), py.clamp(-h.y, h.y));
                let (lx, ly, depth) = if qx == px && qy == py {
                    // Centre inside the box: leave through the nearest face.
                    let (ex, ey) = (h.x - px.abs(), h.y - py.abs());
                    if ex < ey {
                        (px.signum_or_one(), 0.0, ex + radius)
                    } else {
                        (0.0, py.signum_or_one(), ey + radius)
                    }
                } else {
                    let (ex, ey) = (px - qx, py - qy);
                    let d = norm(ex, ey);
                    let depth = radius - d;
                    if depth <= tolerance {
                        return None;
                    }
                    (ex / d, ey / d, depth)
                };
                Some(Penetration { normal: [cos * lx - sin * ly, sin * lx + cos * ly], depth })
            }
        }
    }
}

/// Length of (x, y). Plain `sqrt(x^2 + y^2)`: `f64::hypot` guards against
/// overflow we cannot have at arena scales and costs several times more.
#[inline]
pub(crate) fn norm(x: f64, y: f64) -> f64 {
    (x * x + y * y).sqrt()
}

/// How a disc (`c`, `r`) penetrates another disc (`o`, `ro`), pushing the
/// first away from the second; `None` when they overlap by at most
/// `tolerance`.
pub(crate) fn disc_penetration(c: [f64; 2], r: f64, o: [f64; 2], ro: f64, tolerance: f64) -> Option<Penetration> {
    let (dx, dy) = (c[0] - o[0], c[1] - o[1]);
    let reach = r + ro;
    let d2 = dx * dx + dy * dy;
    if d2 >= (reach - tolerance).max(0.0).powi(2) {
        return None;
    }
    let d = d2.sqrt();
    let depth = reach - d;
    if depth <= tolerance {
        return None;
    }
    // Coincident centres: any direction separates them; pick +x.
    let normal = if d > 0.0 { [dx / d, dy / d] } else { [1.0, 0.0] };
    Some(Penetration { normal, depth })
}

trait SignumOrOne {
    fn signum_or_one(self) -> f64;
}

impl SignumOrOne for f64 {
    /// -1 for negative numbers, +1 otherwise (including 0).
    fn signum_or_one(self) -> f64 {
        if self < 0.0 { -1.0 } else { 1.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rays_hit_circles_and_rotated_boxes() {
        let c = Shape::circle([1.0, 0.0], 0.1);
        assert!((c.cast_ray([0.0, 0.0], [1.0, 0.0], 2.0).unwrap() - 0.9).abs() < 1e-12);
        assert_eq!(c.cast_ray([0.0, 0.0], [-1.0, 0.0], 2.0), None);
        assert_eq!(c.cast_ray([1.0, 0.05], [1.0, 0.0], 2.0), Some(0.0));
        // A wall along y from (0.5, -1) to (0.5, 1), 2 cm thick.
        let w = Shape::wall([0.5, -1.0], [0.5, 1.0], 0.02);
        assert!((w.cast_ray([0.0, 0.3], [1.0, 0.0], 1.0).unwrap() - 0.49).abs() < 1e-12);
        assert!((w.distance_to([0.0, 0.3]) - 0.49).abs() < 1e-12);
        assert!((w.distance_to([0.6, 1.1]) - (0.09f64).hypot(0.1)).abs() < 1e-12);
        assert_eq!(w.distance_to([0.5, 0.0]), 0.0);
        assert!((c.distance_to([0.0, 0.0]) - 0.9).abs() < 1e-12);
        let a = w.aabb();
        assert!((a[0] - 0.49).abs() < 1e-12 && (a[2] - 0.51).abs() < 1e-12 && (a[3] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn discs_are_pushed_out_along_the_shortest_way() {
        let w = Shape::wall([0.5, -1.0], [0.5, 1.0], 0.02);
        let p = w.penetration([0.45, 0.0], 0.064, 0.0).unwrap();
        assert!((p.normal[0] + 1.0).abs() < 1e-12 && p.normal[1].abs() < 1e-12);
        assert!((p.depth - (0.064 - 0.04)).abs() < 1e-12);
        assert!(w.penetration([0.40, 0.0], 0.064, 0.0).is_none());
        // Centre inside the box, nearer the right face.
        let p = w.penetration([0.505, 0.0], 0.064, 0.0).unwrap();
        assert!((p.normal[0] - 1.0).abs() < 1e-12);
        assert!((p.depth - (0.005 + 0.064)).abs() < 1e-12);
        let d = disc_penetration([0.0, 0.0], 0.064, [0.1, 0.0], 0.064, 0.0).unwrap();
        assert!((d.normal[0] + 1.0).abs() < 1e-12 && (d.depth - 0.028).abs() < 1e-12);
    }
}
