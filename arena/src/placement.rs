//! Drawing a layout before an evaluation (section 4.2): obstacle positions
//! and robot poses, uniformly at random, "verifying that each object does not
//! overlap with walls or other objects".
//!
//! Objects are placed one at a time by rejection sampling (largest
//! cylinders first, then robots). An object that finds no free spot in
//! [`OBJECT_ATTEMPTS`] draws restarts the whole layout; after
//! [`LAYOUT_ATTEMPTS`] layouts the environment is reported as too dense,
//! with its name and density. Layouts denser than any packing of discs
//! can be are refused at once.

use protocol::Pose;
use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::ArenaError;
use crate::environment::{Environment, Start};
use crate::geometry::{Shape, disc_penetration};
use crate::robot::{BODY_OFFSET, BODY_RADIUS, wrap_angle};

/// Draws per object before the layout is restarted.
pub const OBJECT_ATTEMPTS: usize = 1000;

/// Layouts tried before giving up.
pub const LAYOUT_ATTEMPTS: usize = 10;

/// Gap left between any two placed objects (and walls), metres, so that no
/// robot starts an evaluation already in contact.
pub const CLEARANCE: f64 = 0.001;

/// Densest packing of equal discs in the plane (hexagonal, pi / sqrt 12):
/// no layout denser than this can exist.
const MAX_PACKING: f64 = 0.9069;

/// A cylindrical obstacle as placed for a round.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
pub struct Cylinder {
    pub x: f64,
    pub y: f64,
    pub radius: f64,
}

/// The drawn layout: random cylinders and one pose per robot (`None` for
/// robots that have no body).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Layout {
    pub cylinders: Vec<Cylinder>,
    pub poses: Vec<Option<Pose>>,
}

/// Draws a layout for `env`. `fixed` is its fixed geometry
/// ([`Environment::fixed_shapes`]); `placed[i]` says whether robot i gets a
/// body; `cylinders`, when given, are kept instead of drawing new ones;
/// `poses`, when given, are the robots' start poses (a robot without one is
/// drawn), placed before the obstacles, which go around them.
pub(crate) fn place(
    env: &Environment,
    fixed: &[Shape],
    placed: &[bool],
    cylinders: Option<&[Cylinder]>,
    poses: Option<&[Option<Pose>]>,
    rng: &mut impl Rng,
) -> Result<Layout, ArenaError> {
    let robots = placed.iter().filter(|&&p| p).count();
    let radii: Vec<f64> = match cylinders {
        Some(_) => vec![],
        None => {
            let mut r: Vec<f64> =
                env.cylinders.iter().flat_map(|g| std::iter::repeat_n(0.5 * g.diameter, g.count)).collect();
            // Largest first: they are the hardest to fit. Stable, so the draw
            // order is a function of the environment only.
            r.sort_by(|a, b| b.total_cmp(a));
            r
        }
    };
    let obstacles = cylinders.map_or(radii.len(), |c| c.len());
    let too_dense = |attempts| {
        let pi = std::f64::consts::PI;
        let occupied = radii.iter().chain(cylinders.iter().flat_map(|c| c.iter().map(|c| &c.radius)));
        let occupied: f64 = occupied.map(|r| pi * r * r).sum::<f64>() + robots as f64 * pi * BODY_RADIUS * BODY_RADIUS;
        let free = free_area(env, fixed);
        ArenaError::Placement {
            environment: env.name.clone(),
            obstacles,
            robots,
            occupied,
            free,
            density: if free > 0.0 { occupied / free } else { f64::INFINITY },
            attempts,
        }
    };
    if let ArenaError::Placement { density, .. } = too_dense(0)
        && env.interior().is_some()
        && density > MAX_PACKING
    {
        return Err(too_dense(0));
    }
    for _ in 0..LAYOUT_ATTEMPTS {
        if let Some(layout) = try_place(env, fixed, placed, cylinders, poses, &radii, rng) {
            return Ok(layout);
        }
    }
    Err(too_dense(LAYOUT_ATTEMPTS))
}

/// Interior area minus the fixtures' footprints (fixtures are assumed not
/// to overlap each other), m^2. Infinite when unbounded.
fn free_area(env: &Environment, fixed: &[Shape]) -> f64 {
    match env.interior() {
        None => f64::INFINITY,
        Some([x0, y0, x1, y1]) => {
            // The first four fixed shapes are the bounding walls, outside.
            let fixtures: f64 = fixed.iter().skip(4).map(Shape::area).sum();
            ((x1 - x0) * (y1 - y0) - fixtures).max(0.0)
        }
    }
}

/// Discs placed so far (centre, radius), to test new ones against.
struct Occupied(Vec<([f64; 2], f64)>);

impl Occupied {
    fn is_free(&self, fixed: &[Shape], c: [f64; 2], r: f64) -> bool {
        fixed.iter().all(|s| s.penetration(c, r, -CLEARANCE).is_none())
            && self.0.iter().all(|&(o, ro)| disc_penetration(c, r, o, ro, -CLEARANCE).is_none())
    }
}

/// A uniform point of the interior at least `r` + clearance from its edges.
fn uniform_point(interior: [f64; 4], r: f64, rng: &mut impl Rng) -> Option<[f64; 2]> {
    let m = r + CLEARANCE;
    let (x0, y0, x1, y1) = (interior[0] + m, interior[1] + m, interior[2] - m, interior[3] - m);
    if x0 > x1 || y0 > y1 {
        return None;
    }
    Some([x0 + (x1 - x0) * rng.random::<f64>(), y0 + (y1 - y0) * rng.random::<f64>()])
}

fn uniform_heading(rng: &mut impl Rng) -> f64 {
    wrap_angle(std::f64::consts::TAU * rng.random::<f64>() - std::f64::consts::PI)
}

/// The axle pose of a robot whose body is centred at `c`, heading `theta`.
fn pose_of_body(c: [f64; 2], theta: f64) -> Pose {
    let (s, k) = theta.sin_cos();
    Pose { x: c[0] - BODY_OFFSET * k, y: c[1] - BODY_OFFSET * s, theta }
}

fn try_place(
    env: &Environment,
    fixed: &[Shape],
    placed: &[bool],
    cylinders: Option<&[Cylinder]>,
    given: Option<&[Option<Pose>]>,
    radii: &[f64],
    rng: &mut impl Rng,
) -> Option<Layout> {
    let mut occupied = Occupied(Vec::new());
    let mut poses: Vec<Option<Pose>> = vec![None; placed.len()];
    let given_pose = |i: usize| given.and_then(|g| g.get(i).copied().flatten());

    // Given poses come first, as a lattice's: obstacles go around them.
    for (i, _) in placed.iter().enumerate().filter(|(_, p)| **p) {
        if let Some(pose) = given_pose(i) {
            let (s, k) = pose.theta.sin_cos();
            let c = [pose.x + BODY_OFFSET * k, pose.y + BODY_OFFSET * s];
            occupied.0.push((c, BODY_RADIUS));
            poses[i] = Some(pose);
        }
    }

    // Robots on a lattice come first: their positions are given, obstacles
    // go around them.
    if let Start::Lattice { spacing } = env.start {
        let n = placed.iter().filter(|&&p| p).count();
        let columns = (n as f64).sqrt().ceil().max(1.0) as usize;
        let rows = n.div_ceil(columns);
        let centre = env.interior().map_or([0.0, 0.0], |[x0, y0, x1, y1]| [0.5 * (x0 + x1), 0.5 * (y0 + y1)]);
        let robots = placed.iter().enumerate().filter(|(_, p)| **p).map(|(i, _)| i);
        for (k, i) in robots.enumerate().filter(|&(_, i)| given_pose(i).is_none()) {
            let (col, row) = ((k % columns) as f64, (k / columns) as f64);
            let c = [
                centre[0] + (col - 0.5 * (columns as f64 - 1.0)) * spacing,
                centre[1] + (row - 0.5 * (rows as f64 - 1.0)) * spacing,
            ];
            if !occupied.is_free(fixed, c, BODY_RADIUS) {
                return None;
            }
            occupied.0.push((c, BODY_RADIUS));
            poses[i] = Some(pose_of_body(c, uniform_heading(rng)));
        }
    }

    let cylinders = match cylinders {
        Some(kept) => {
            occupied.0.extend(kept.iter().map(|c| ([c.x, c.y], c.radius)));
            kept.to_vec()
        }
        None => {
            let mut drawn = Vec::with_capacity(radii.len());
            for &r in radii {
                let interior = env.interior()?;
                let c = (0..OBJECT_ATTEMPTS)
                    .filter_map(|_| uniform_point(interior, r, rng))
                    .find(|&c| occupied.is_free(fixed, c, r))?;
                occupied.0.push((c, r));
                drawn.push(Cylinder { x: c[0], y: c[1], radius: r });
            }
            drawn
        }
    };

    if env.start == Start::Uniform {
        let interior = env.interior()?;
        for (i, _) in placed.iter().enumerate().filter(|(i, p)| **p && given_pose(*i).is_none()) {
            let (c, theta) = (0..OBJECT_ATTEMPTS)
                .filter_map(|_| {
                    let theta = uniform_heading(rng);
                    uniform_point(interior, BODY_RADIUS, rng).map(|c| (c, theta))
                })
                .find(|&(c, _)| occupied.is_free(fixed, c, BODY_RADIUS))?;
            occupied.0.push((c, BODY_RADIUS));
            poses[i] = Some(pose_of_body(c, theta));
        }
    }
    debug_assert!(poses.iter().zip(placed).all(|(p, &want)| p.is_some() == want));
    Some(Layout { cylinders, poses })
}
