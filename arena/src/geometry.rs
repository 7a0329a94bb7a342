//! The fixed shapes of a world (cylinders, and walls and rectangles as
//! oriented boxes) and the two questions asked of them: where does a ray hit,
//! and how deep does a disc penetrate. Both in closed form: a ray against a
//! disc solves the quadratic, a ray against a box clips it by the box's two
//! slabs (the same arithmetic, operation for operation, as parry2d 0.25's
//! `Ball` and `Cuboid` casts, which the world used before, so results are
//! bit for bit the same); a disc against a box clamps its centre into the
//! box.

/// An axis-aligned bounding box: min x, min y, max x, max y.
pub type Aabb = [f64; 4];

/// A fixed obstacle: a cylinder, or a box (walls and rectangles).
#[derive(Clone, Debug)]
pub(crate) enum Shape {
    Circle {
        centre: [f64; 2],
        radius: f64,
    },
    /// A box of half extents `half` along its own axes, rotated so that its
    /// first axis is (`cos`, `sin`).
    Box {
        centre: [f64; 2],
        cos: f64,
        sin: f64,
        half: [f64; 2],
    },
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
        Shape::Circle { centre, radius }
    }

    /// A box of half extents `half` centred on `centre`, rotated by `angle`.
    pub fn rectangle(centre: [f64; 2], half: [f64; 2], angle: f64) -> Shape {
        let (sin, cos) = angle.sin_cos();
        Shape::Box { centre, cos, sin, half }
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
            Shape::Circle { radius, .. } => *radius,
            Shape::Box { half, .. } => norm(half[0], half[1]),
        }
    }

    pub fn aabb(&self) -> Aabb {
        let [x, y] = self.centre();
        let (hx, hy) = match self {
            Shape::Circle { radius, .. } => (*radius, *radius),
            Shape::Box { cos, sin, half, .. } => {
                (cos.abs() * half[0] + sin.abs() * half[1], sin.abs() * half[0] + cos.abs() * half[1])
            }
        };
        [x - hx, y - hy, x + hx, y + hy]
    }

    /// Area of the shape's footprint, m^2.
    pub fn area(&self) -> f64 {
        match self {
            Shape::Circle { radius, .. } => std::f64::consts::PI * radius * radius,
            Shape::Box { half, .. } => 4.0 * half[0] * half[1],
        }
    }

    /// Distance from `p` to the shape, 0 inside it.
    #[cfg(test)]
    pub fn distance_to(&self, p: [f64; 2]) -> f64 {
        match self {
            Shape::Circle { centre, radius } => (norm(p[0] - centre[0], p[1] - centre[1]) - radius).max(0.0),
            Shape::Box { centre, cos, sin, half } => {
                let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
                let (px, py) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                norm((px.abs() - half[0]).max(0.0), (py.abs() - half[1]).max(0.0))
            }
        }
    }

    /// Distance along the unit direction `dir` from `origin` to the shape's
    /// surface, if it is at most `max`. 0 when `origin` is inside the shape
    /// (a sensor pressed into an obstacle touches it).
    pub fn cast_ray(&self, origin: [f64; 2], dir: [f64; 2], max: f64) -> Option<f64> {
        match self {
            Shape::Circle { centre, radius } => {
                ray_disc([origin[0] - centre[0], origin[1] - centre[1]], dir, *radius, max)
            }
            Shape::Box { centre, cos, sin, half } => {
                let (dx, dy) = (origin[0] - centre[0], origin[1] - centre[1]);
                let o = [cos * dx + sin * dy, -sin * dx + cos * dy];
                let d = [cos * dir[0] + sin * dir[1], -sin * dir[0] + cos * dir[1]];
                ray_box(o, d, *half, max)
            }
        }
    }

    /// Whether a disc of `radius` centred at `c` lies wholly outside the
    /// shape, apart from it by more than nothing. Squared distances, no
    /// square root: what a cull needs.
    #[inline]
    pub fn clear_of(&self, c: [f64; 2], radius: f64) -> bool {
        match self {
            Shape::Circle { centre, radius: r } => {
                let (dx, dy) = (c[0] - centre[0], c[1] - centre[1]);
                dx * dx + dy * dy > (r + radius) * (r + radius)
            }
            Shape::Box { centre, cos, sin, half } => {
                let (dx, dy) = (c[0] - centre[0], c[1] - centre[1]);
                let (px, py) = (cos * dx + sin * dy, -sin * dx + cos * dy);
                let (gx, gy) = (positive_part(px.abs() - half[0]), positive_part(py.abs() - half[1]));
                gx * gx + gy * gy > radius * radius
            }
        }
    }

    /// Whether [`penetration`](Self::penetration) finds an overlap: the same
    /// arithmetic, without working out the push.
    #[inline]
    pub fn penetrates(&self, c: [f64; 2], radius: f64, tolerance: f64) -> bool {
        match self {
            Shape::Circle { centre, radius: r } => discs_penetrate(c, radius, *centre, *r, tolerance),
            Shape::Box { centre, cos, sin, half } => {
                let (dx, dy) = (c[0] - centre[0], c[1] - centre[1]);
                let (px, py) =
                    if *sin == 0.0 && *cos == 1.0 { (dx, dy) } else { (cos * dx + sin * dy, -sin * dx + cos * dy) };
                let h = *half;
                if px.abs() - h[0] >= radius - tolerance || py.abs() - h[1] >= radius - tolerance {
                    return false;
                }
                let (qx, qy) = (px.clamp(-h[0], h[0]), py.clamp(-h[1], h[1]));
                if qx == px && qy == py {
                    return true; // the centre is inside the box
                }
                radius - norm(px - qx, py - qy) > tolerance
            }
        }
    }

    /// How a disc of `radius` centred at `c` penetrates the shape, or `None`
    /// when they do not overlap by more than `tolerance`.
    #[inline]
    pub fn penetration(&self, c: [f64; 2], radius: f64, tolerance: f64) -> Option<Penetration> {
        match self {
            Shape::Circle { centre, radius: r } => disc_penetration(c, radius, *centre, *r, tolerance),
            Shape::Box { centre, cos, sin, half } => {
                let (dx, dy) = (c[0] - centre[0], c[1] - centre[1]);
                // An unrotated box (the bounding walls) needs no rotation:
                // the rotation by (1, 0) gives (dx, dy) exactly.
                let (px, py) =
                    if *sin == 0.0 && *cos == 1.0 { (dx, dy) } else { (cos * dx + sin * dy, -sin * dx + cos * dy) };
                let h = *half;
                if px.abs() - h[0] >= radius - tolerance || py.abs() - h[1] >= radius - tolerance {
                    return None; // farther than `radius` along an axis of the box
                }
                let (qx, qy) = (px.clamp(-h[0], h[0]), py.clamp(-h[1], h[1]));
                let (lx, ly, depth) = if qx == px && qy == py {
                    // Centre inside the box: leave through the nearest face.
                    let (ex, ey) = (h[0] - px.abs(), h[1] - py.abs());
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

/// Where a ray from `p` (relative to a disc's centre) along `dir` first
/// meets the disc of `radius`, if within `max`; 0 from inside. Parry2d's
/// `ray_toi_with_ball` (solid), operation for operation.
#[inline]
pub(crate) fn ray_disc(p: [f64; 2], dir: [f64; 2], radius: f64, max: f64) -> Option<f64> {
    let a = dir[0] * dir[0] + dir[1] * dir[1];
    let b = p[0] * dir[0] + p[1] * dir[1];
    let c = (p[0] * p[0] + p[1] * p[1]) - radius * radius;
    ray_disc_with(a, b, c, max)
}

/// [`ray_disc`] from its three coefficients: `a` = |dir|^2, `b` = p . dir,
/// `c` = |p|^2 - radius^2 (callers that cast several rays at one disc
/// compute `c` once).
#[inline]
pub(crate) fn ray_disc_with(a: f64, b: f64, c: f64, max: f64) -> Option<f64> {
    if a == 0.0 {
        return (c <= 0.0 && 0.0 <= max).then_some(0.0);
    }
    if c > 0.0 && b > 0.0 {
        return None;
    }
    let delta = b * b - a * c;
    if delta < 0.0 {
        return None;
    }
    let t = (-b - delta.sqrt()) / a;
    let t = if t <= 0.0 { 0.0 } else { t };
    (t <= max).then_some(t)
}

/// Where a ray from `o` along `d` (both in a box's frame) first meets the
/// box of half extents `half`, if within `max`; 0 from inside. Parry2d's
/// `Aabb::cast_local_ray` (solid), operation for operation: the slab test.
#[inline]
pub(crate) fn ray_box(o: [f64; 2], d: [f64; 2], half: [f64; 2], max: f64) -> Option<f64> {
    let mut tmin: f64 = 0.0;
    let mut tmax: f64 = max;
    for i in 0..2 {
        let (lo, hi) = (-half[i], half[i]);
        if d[i] == 0.0 {
            if o[i] < lo || o[i] > hi {
                return None;
            }
        } else {
            let denom = 1.0 / d[i];
            let mut near = (lo - o[i]) * denom;
            let mut far = (hi - o[i]) * denom;
            if near > far {
                std::mem::swap(&mut near, &mut far);
            }
            // Comparisons rather than `f64::max` and `min`, whose NaN rules
            // cost instructions (no NaN reaches here).
            if near > tmin {
                tmin = near;
            }
            if far < tmax {
                tmax = far;
            }
            if tmin > tmax {
                return None;
            }
        }
    }
    Some(tmin)
}

/// The largest whole number not above `x`, for |x| < 2^63: `f64::floor`
/// without the library call it is on processors without SSE 4.1.
#[inline]
pub(crate) fn floor(x: f64) -> i64 {
    let t = x as i64;
    if (t as f64) > x { t - 1 } else { t }
}

/// `x.max(0.0)` for a number that is not NaN, in one comparison (the NaN
/// rules of `f64::max` cost instructions on the hot path).
#[inline]
pub(crate) fn positive_part(x: f64) -> f64 {
    if x > 0.0 { x } else { 0.0 }
}

/// Length of (x, y). Plain `sqrt(x^2 + y^2)`: `f64::hypot` guards against
/// overflow we cannot have at arena scales and costs several times more.
#[inline]
pub(crate) fn norm(x: f64, y: f64) -> f64 {
    (x * x + y * y).sqrt()
}

/// Whether [`disc_penetration`] finds an overlap: the same arithmetic,
/// without working out the push.
#[inline]
pub(crate) fn discs_penetrate(c: [f64; 2], r: f64, o: [f64; 2], ro: f64, tolerance: f64) -> bool {
    let (dx, dy) = (c[0] - o[0], c[1] - o[1]);
    let reach = r + ro;
    let d2 = dx * dx + dy * dy;
    if d2 >= positive_part(reach - tolerance).powi(2) {
        return false;
    }
    reach - d2.sqrt() > tolerance
}

/// How a disc (`c`, `r`) penetrates another disc (`o`, `ro`), pushing the
/// first away from the second; `None` when they overlap by at most
/// `tolerance`.
pub(crate) fn disc_penetration(c: [f64; 2], r: f64, o: [f64; 2], ro: f64, tolerance: f64) -> Option<Penetration> {
    let (dx, dy) = (c[0] - o[0], c[1] - o[1]);
    let reach = r + ro;
    let d2 = dx * dx + dy * dy;
    if d2 >= positive_part(reach - tolerance).powi(2) {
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
    use proptest::prelude::*;

    proptest! {
        /// The quick overlap tests say what the full ones find, and a disc
        /// said to be clear of a shape is.
        #[test]
        fn quick_tests_agree_with_the_full_ones(
            x in -0.4f64..0.4, y in -0.4f64..0.4, radius in 0.0f64..0.1, margin in 0.0f64..0.05,
            tolerance in prop::sample::select(vec![0.0, 1e-9, -0.02]),
            (sx, sy, w, h, a, box_) in (-0.2f64..0.2, -0.2f64..0.2, 0.005f64..0.3, 0.005f64..0.1, -3.2f64..3.2, any::<bool>()),
        ) {
            let shape = if box_ { Shape::rectangle([sx, sy], [w, h], a) } else { Shape::circle([sx, sy], w) };
            let c = [x, y];
            prop_assert_eq!(shape.penetrates(c, radius, tolerance), shape.penetration(c, radius, tolerance).is_some());
            prop_assert_eq!(
                discs_penetrate(c, radius, [sx, sy], w, tolerance),
                disc_penetration(c, radius, [sx, sy], w, tolerance).is_some()
            );
            if shape.clear_of(c, radius + margin) {
                prop_assert!(shape.distance_to(c) > radius + margin - 1e-12);
            }
        }
    }

    #[test]
    fn floor_agrees_with_the_library() {
        for x in [0.0, -0.0, 0.5, -0.5, 1.0, -1.0, 2.999_999, -2.000_001, 1e15 + 0.5, -1e15 - 0.5, 12345.678, -0.0001] {
            assert_eq!(floor(x), x.floor() as i64, "{x}");
        }
        let mut x = -1000.0;
        while x < 1000.0 {
            assert_eq!(floor(x), x.floor() as i64, "{x}");
            x += 0.013_7;
        }
    }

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
