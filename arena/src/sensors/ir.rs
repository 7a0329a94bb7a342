//! The nine infrared proximity sensors (section 3.1).
//!
//! A reading is made the way the real robot makes it:
//! 1. the physical distance from the sensor to the nearest surface in its
//!    field of view, found by casting [`RAYS_PER_SENSOR`] rays (Enki's model:
//!    -15, 0 and +15 degrees around the sensor axis, so that a 2 cm cylinder
//!    in front of a sensor is never missed, while one between two sensors may
//!    be, as in section 6.2);
//! 2. the raw response to that distance, measured on a real robot
//!    ([`RESPONSE`], linear interpolation), plus its measured Gaussian noise;
//! 3. the robot's inversion of the raw value back to a distance through the
//!    same table, normalised to a proximity: 1 touching, 0 at
//!    [`IR_RANGE`] = 10 cm or more (section 3.1).
//!
//! Without noise, step 3 undoes step 2 exactly, so the proximity is
//! `1 - d / 0.1` clamped to [0, 1].

use rand::RngCore;

use crate::geometry;
use crate::noise::gaussian::standard_normal;

/// Distance at and beyond which the normalised proximity is 0, metres
/// (section 3.1).
pub const IR_RANGE: f64 = 0.10;

/// Length of the rays cast for each sensor, metres. Beyond 15 cm the raw
/// response (23 at 15.3 cm, noise 52 %) exceeds its value at 10 cm (67)
/// with probability below 1e-4, so what lies further cannot make a reading
/// other than 0.
pub const IR_RAY_LENGTH: f64 = 0.15;

/// Rays per sensor and their angles around the sensor's axis (Enki).
pub const RAYS_PER_SENSOR: usize = 3;
pub const RAY_ANGLES_DEGREES: [f64; RAYS_PER_SENSOR] = [-15.0, 0.0, 15.0];

/// Where each sensor sits on the robot and which way it faces: the
/// robot's data, in `protocol` because it says what each `ir[k]` of a
/// reading means (controllers that weigh sensors by direction use it too).
pub use protocol::{IR_SENSOR_POSES as SENSOR_POSES, SensorPose};

/// Farthest any ray reaches from the axle midpoint, metres: the broad phase
/// must return every obstacle within this distance.
pub fn reach() -> f64 {
    SENSOR_POSES.iter().map(|s| s.x.hypot(s.y)).fold(0.0, f64::max) + IR_RAY_LENGTH
}

/// The sensors' rays in the robot frame, computed once.
#[derive(Clone, Debug)]
pub(crate) struct Rig {
    /// [`reach`], computed once.
    pub reach: f64,
    origins: [[f64; 2]; protocol::IR_SENSORS],
    /// Each sensor's axis, a unit vector.
    axes: [[f64; 2]; protocol::IR_SENSORS],
    dirs: [[[f64; 2]; RAYS_PER_SENSOR]; protocol::IR_SENSORS],
    /// |dir|^2 of each ray (1 up to rounding), as a ray cast uses it.
    dir_norms: [[f64; RAYS_PER_SENSOR]; protocol::IR_SENSORS],
}

/// Something an IR ray can hit, in the robot's frame (axle midpoint at the
/// origin, heading along +x).
#[derive(Clone, Copy, Debug)]
pub(crate) enum Target {
    Disc {
        centre: [f64; 2],
        radius: f64,
    },
    /// A box whose first axis is the unit vector `axis`.
    Box {
        centre: [f64; 2],
        axis: [f64; 2],
        half: [f64; 2],
    },
    /// The inner face of a bounding wall, seen from inside the arena: the
    /// points x with `normal . x = offset` (`normal` a unit vector pointing
    /// out of the arena). Within a bounded arena's interior the four faces
    /// stand for the four wall boxes exactly: a ray from inside leaves the
    /// interior through the nearest face it meets, into the wall behind it
    /// (the walls overlap at the corners), which is where the boxes' first
    /// hit is; a sensor beyond a face (a body pressed into the wall within
    /// the contact tolerance) is inside that wall's box, distance 0.
    Face {
        normal: [f64; 2],
        offset: f64,
    },
}

/// sin and cos of the rays' largest angle off a sensor's axis (15 degrees,
/// [`RAY_ANGLES_DEGREES`]): a disc wholly beyond the lines at that angle
/// meets none of the sensor's rays.
const WEDGE_SIN: f64 = 0.258_819_045_102_520_74;
const WEDGE_COS: f64 = 0.965_925_826_289_068_3;

/// What the wedge test adds to a disc's radius, metres: rounding in the
/// test must never reject a disc a ray would graze.
const WEDGE_MARGIN: f64 = 1e-9;

impl Rig {
    pub fn new() -> Rig {
        let mut rig = Rig {
            reach: reach(),
            origins: [[0.0; 2]; protocol::IR_SENSORS],
            axes: [[0.0; 2]; protocol::IR_SENSORS],
            dirs: [[[0.0; 2]; RAYS_PER_SENSOR]; protocol::IR_SENSORS],
            dir_norms: [[0.0; RAYS_PER_SENSOR]; protocol::IR_SENSORS],
        };
        for (s, pose) in SENSOR_POSES.iter().enumerate() {
            rig.origins[s] = [pose.x, pose.y];
            let (sin, cos) = pose.yaw.sin_cos();
            rig.axes[s] = [cos, sin];
            for (r, a) in RAY_ANGLES_DEGREES.iter().enumerate() {
                let (sin, cos) = (pose.yaw + a.to_radians()).sin_cos();
                rig.dirs[s][r] = [cos, sin];
                rig.dir_norms[s][r] = cos * cos + sin * sin;
            }
        }
        rig
    }

    /// The distance from each sensor to the nearest surface its rays meet
    /// within [`IR_RAY_LENGTH`] (`None`: nothing), among `targets`.
    ///
    /// Everything is in the robot's frame, where the rays are constants. A
    /// target is skipped for a sensor when it lies wholly behind the
    /// sensor (every ray points forwards, within 15 degrees of the axis),
    /// farther than a ray reaches, or (a disc) wholly beside the wedge the
    /// rays span; otherwise each ray is cast (closed form,
    /// [`geometry::ray_disc_with`], [`geometry::ray_box`], a division for a
    /// face) up to the nearest hit so far. Targets are taken in order for
    /// every sensor, as the world hands them over.
    pub fn scan(&self, targets: &[Target]) -> [Option<f64>; protocol::IR_SENSORS] {
        let mut best = [IR_RAY_LENGTH; protocol::IR_SENSORS];
        let mut hit = [false; protocol::IR_SENSORS];
        for target in targets {
            match *target {
                Target::Disc { centre: q, radius } => {
                    let r2 = radius * radius;
                    for s in 0..protocol::IR_SENSORS {
                        let p = [self.origins[s][0] - q[0], self.origins[s][1] - q[1]];
                        let u = self.axes[s];
                        if p[0] * u[0] + p[1] * u[1] > radius {
                            continue;
                        }
                        // Every ray's hit is at least |p| - radius away.
                        let pp = p[0] * p[0] + p[1] * p[1];
                        let far = (best[s] + radius) * (best[s] + radius);
                        if pp > far {
                            continue;
                        }
                        // Beside the sensor's wedge of rays: the disc's
                        // centre lies farther than its radius beyond the
                        // boundary line on its side (a = how far ahead, l =
                        // how far aside; the wedge's points have
                        // l cos 15 - a sin 15 <= 0).
                        let ahead = -(p[0] * u[0] + p[1] * u[1]);
                        let aside = (p[0] * u[1] - p[1] * u[0]).abs();
                        if aside * WEDGE_COS - ahead * WEDGE_SIN > radius + WEDGE_MARGIN {
                            continue;
                        }
                        let c = pp - r2;
                        for r in 0..RAYS_PER_SENSOR {
                            let d = self.dirs[s][r];
                            let b = p[0] * d[0] + p[1] * d[1];
                            if let Some(t) = geometry::ray_disc_with(self.dir_norms[s][r], b, c, best[s]) {
                                best[s] = t;
                                hit[s] = true;
                            }
                        }
                    }
                }
                Target::Box { centre: q, axis: a, half } => {
                    let rot = |v: [f64; 2]| [a[0] * v[0] + a[1] * v[1], -a[1] * v[0] + a[0] * v[1]];
                    for s in 0..protocol::IR_SENSORS {
                        let o = rot([self.origins[s][0] - q[0], self.origins[s][1] - q[1]]);
                        // The distance from the sensor to the box, by axis
                        // first (one comparison each, no `f64::max`).
                        let gap = [o[0].abs() - half[0], o[1].abs() - half[1]];
                        if gap[0] > best[s] || gap[1] > best[s] {
                            continue;
                        }
                        let gap = [geometry::positive_part(gap[0]), geometry::positive_part(gap[1])];
                        if gap[0] * gap[0] + gap[1] * gap[1] > best[s] * best[s] {
                            continue;
                        }
                        let u = rot(self.axes[s]);
                        // The box's farthest point along the axis, from the sensor.
                        let ahead = half[0] * u[0].abs() + half[1] * u[1].abs() - (o[0] * u[0] + o[1] * u[1]);
                        if ahead < 0.0 {
                            continue;
                        }
                        for r in 0..RAYS_PER_SENSOR {
                            if let Some(t) = geometry::ray_box(o, rot(self.dirs[s][r]), half, best[s]) {
                                best[s] = t;
                                hit[s] = true;
                            }
                        }
                    }
                }
                Target::Face { normal: n, offset } => {
                    for s in 0..protocol::IR_SENSORS {
                        // How far the face lies ahead of the sensor, along
                        // its normal.
                        let gap = offset - (n[0] * self.origins[s][0] + n[1] * self.origins[s][1]);
                        if gap > best[s] {
                            continue;
                        }
                        if gap <= 0.0 {
                            best[s] = 0.0;
                            hit[s] = true;
                            continue;
                        }
                        for r in 0..RAYS_PER_SENSOR {
                            let d = self.dirs[s][r];
                            // Closing speed: the ray meets the face at
                            // gap / towards, if that is nearer than the best.
                            let towards = n[0] * d[0] + n[1] * d[1];
                            if gap < best[s] * towards {
                                best[s] = gap / towards;
                                hit[s] = true;
                            }
                        }
                    }
                }
            }
        }
        std::array::from_fn(|s| hit[s].then_some(best[s]))
    }
}

/// One row of the measured response: distance (m), mean raw value, and the
/// noise standard deviation as a fraction of the raw value.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ResponseRow {
    pub distance: f64,
    pub raw: f64,
    pub noise: f64,
}

const fn row(distance: f64, raw: f64, noise: f64) -> ResponseRow {
    ResponseRow { distance, raw, noise }
}

/// Raw response of a Khepera III IR sensor against distance, measured on a
/// real robot (Webots lookup table, `shared/reference/khepera3.md`).
/// Strictly decreasing in raw value, so it can be inverted.
#[allow(clippy::approx_constant)] // 0.5235 is a measured noise fraction, not pi / 6.
pub const RESPONSE: [ResponseRow; 21] = [
    row(0.0, 3983.0, 0.0015),
    row(0.0045, 3967.0, 0.0010),
    row(0.009, 3947.0, 0.0024),
    row(0.0135, 3561.0, 0.0955),
    row(0.018, 2645.0, 0.1913),
    row(0.0225, 1945.0, 0.2228),
    row(0.027, 1426.0, 0.2336),
    row(0.0315, 1093.0, 0.2315),
    row(0.036, 841.0, 0.2403),
    row(0.0405, 653.0, 0.2669),
    row(0.0495, 420.0, 0.2315),
    row(0.0585, 284.0, 0.2059),
    row(0.0675, 193.0, 0.1462),
    row(0.0765, 138.0, 0.1477),
    row(0.0855, 101.0, 0.1195),
    row(0.0945, 78.0, 0.1478),
    row(0.1035, 60.0, 0.2162),
    row(0.153, 23.0, 0.5235),
    row(0.252, 11.0, 0.8371),
    row(0.351, 10.0, 0.9243),
    row(0.4455, 7.0, 1.0),
];

/// Spacing of [`RESPONSE`]'s distances, metres: every row's distance is a
/// whole multiple of it, so a cell of this width lies within one segment.
const ROW_SPACING: f64 = 0.0045;

/// Cells of [`ROW_SPACING`] up to the table's last distance.
const CELLS: usize = 99;

/// For each cell of [`ROW_SPACING`], the first row whose distance lies
/// beyond the cell's start: where [`raw_response`]'s search starts.
const SEGMENT: [u8; CELLS] = {
    let mut out = [0u8; CELLS];
    let mut c = 0;
    while c < CELLS {
        let start = c as f64 * ROW_SPACING;
        let mut k = 0;
        while RESPONSE[k].distance <= start {
            k += 1;
        }
        out[c] = k as u8;
        c += 1;
    }
    out
};

/// The segment of the table `distance` falls in: the first row whose
/// distance exceeds it (what a binary search would find), from the cell it
/// lies in, corrected by a step or two where rounding put it in a
/// neighbour. `distance` is strictly between the first and last rows'.
#[inline]
fn segment_of(distance: f64) -> usize {
    let mut k = SEGMENT[((distance * (1.0 / ROW_SPACING)) as u32 as usize).min(CELLS - 1)] as usize;
    while RESPONSE[k].distance <= distance {
        k += 1;
    }
    while RESPONSE[k - 1].distance > distance {
        k -= 1;
    }
    k
}

/// Mean raw response and noise fraction at `distance` (linear interpolation,
/// constant beyond the table's ends).
pub fn raw_response(distance: f64) -> (f64, f64) {
    let last = RESPONSE[RESPONSE.len() - 1];
    if distance <= 0.0 {
        return (RESPONSE[0].raw, RESPONSE[0].noise);
    }
    if distance >= last.distance {
        return (last.raw, last.noise);
    }
    interpolate(distance, segment_of(distance))
}

/// The interpolation of [`raw_response`] in segment `k` (rows k - 1 and k).
#[inline]
fn interpolate(distance: f64, k: usize) -> (f64, f64) {
    let (a, b) = (RESPONSE[k - 1], RESPONSE[k]);
    let t = (distance - a.distance) / (b.distance - a.distance);
    (a.raw + t * (b.raw - a.raw), a.noise + t * (b.noise - a.noise))
}

/// The robot's inversion of a raw value to a distance: the inverse of
/// [`raw_response`]'s mean (values above the table's first row read as
/// touching, below its last as its last distance).
pub fn invert_response(raw: f64) -> f64 {
    invert_from(raw, RESPONSE.len() / 2)
}

/// [`invert_response`] with its search started at row `hint`: the noisy
/// raw value of a distance in segment k is nearly always in segment k or
/// next to it, so the search is a step or two.
#[inline]
fn invert_from(raw: f64, hint: usize) -> f64 {
    let last = RESPONSE[RESPONSE.len() - 1];
    if raw >= RESPONSE[0].raw {
        return 0.0;
    }
    if raw <= last.raw {
        return last.distance;
    }
    // The first row whose raw value is below `raw`: RESPONSE[0].raw > raw
    // and the last row's is below it, so k stays in 1..RESPONSE.len().
    let mut k = hint.clamp(1, RESPONSE.len() - 1);
    while RESPONSE[k].raw >= raw {
        k += 1;
    }
    while RESPONSE[k - 1].raw < raw {
        k -= 1;
    }
    let (a, b) = (RESPONSE[k - 1], RESPONSE[k]);
    let t = (a.raw - raw) / (a.raw - b.raw);
    a.distance + t * (b.distance - a.distance)
}

/// Normalised proximity of an estimated distance: 1 touching, 0 at
/// [`IR_RANGE`] or more (section 3.1).
pub fn normalize(distance: f64) -> f64 {
    (1.0 - distance / IR_RANGE).clamp(0.0, 1.0)
}

/// The normalised reading of a sensor whose nearest surface is at
/// `distance` metres (`None`: nothing within [`IR_RAY_LENGTH`]), with the
/// measured noise scaled by `noise` (0: noise-free).
#[inline]
pub fn reading(distance: Option<f64>, noise: f64, rng: &mut impl RngCore) -> f64 {
    let Some(d) = distance else { return 0.0 };
    if noise == 0.0 {
        return normalize(d);
    }
    let last = RESPONSE[RESPONSE.len() - 1];
    let (k, (raw, fraction)) = if d <= 0.0 {
        (1, (RESPONSE[0].raw, RESPONSE[0].noise))
    } else if d >= last.distance {
        (RESPONSE.len() - 1, (last.raw, last.noise))
    } else {
        let k = segment_of(d);
        (k, interpolate(d, k))
    };
    let z = standard_normal(rng);
    let measured = geometry::positive_part(raw * (1.0 + noise * fraction * z));
    if measured < RAW_BEYOND_RANGE {
        // Inverted, a distance beyond IR_RANGE: proximity 0 without the
        // search.
        return 0.0;
    }
    normalize(invert_from(measured, k))
}

/// Below this raw value the inverted distance lies beyond [`IR_RANGE`], so
/// the proximity is 0: the mean response at 10 cm (rows 15 and 16 of
/// [`RESPONSE`] enclose it) less a margin that rounding in the inversion
/// cannot cross.
const RAW_BEYOND_RANGE: f64 = {
    let (a, b) = (RESPONSE[15], RESPONSE[16]);
    assert!(a.distance < IR_RANGE && IR_RANGE < b.distance);
    let t = (IR_RANGE - a.distance) / (b.distance - a.distance);
    (a.raw + t * (b.raw - a.raw)) * (1.0 - 1e-9)
};

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use protocol::{SimRng, Stream, rng_for};

    #[test]
    fn table_is_strictly_decreasing() {
        for w in RESPONSE.windows(2) {
            assert!(w[0].distance < w[1].distance && w[0].raw > w[1].raw, "{w:?}");
        }
    }

    #[test]
    fn noiseless_readings_are_linear_in_distance() {
        let mut rng: SimRng = rng_for(1, Stream::SensorNoise, 0, 0);
        assert_eq!(reading(Some(0.0), 0.0, &mut rng), 1.0);
        assert!((reading(Some(0.03), 0.0, &mut rng) - 0.7).abs() < 1e-12);
        assert_eq!(reading(Some(0.1), 0.0, &mut rng), 0.0);
        assert_eq!(reading(Some(0.12), 0.0, &mut rng), 0.0);
        assert_eq!(reading(None, 1.0, &mut rng), 0.0);
    }

    #[test]
    fn noisy_readings_scatter_around_the_truth() {
        let mut rng: SimRng = rng_for(2, Stream::SensorNoise, 0, 0);
        let n = 4000;
        let xs: Vec<f64> = (0..n).map(|_| reading(Some(0.05), 1.0, &mut rng)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let sd = (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
        // 23 % raw noise at 5 cm is about 1 cm of distance, 0.1 of proximity.
        assert!((mean - 0.5).abs() < 0.03, "{mean}");
        assert!(sd > 0.03 && sd < 0.2, "{sd}");
        assert!(xs.iter().all(|x| (0.0..=1.0).contains(x)));
    }

    /// Every ray of `rig` cast against every shape, without culling: the
    /// reference the scan's shortcuts must agree with.
    fn brute_force(rig: &Rig, shapes: &[geometry::Shape]) -> [Option<f64>; protocol::IR_SENSORS] {
        std::array::from_fn(|s| {
            let mut best: Option<f64> = None;
            for dir in rig.dirs[s] {
                for shape in shapes {
                    if let Some(t) = shape.cast_ray(rig.origins[s], dir, IR_RAY_LENGTH) {
                        best = Some(best.map_or(t, |b: f64| b.min(t)));
                    }
                }
            }
            best
        })
    }

    proptest! {
        /// The robot at the origin facing +x (robot and world frames are
        /// one) in a square arena with discs around it: the scan, with its
        /// wedge test and the walls as faces, finds what casting every ray
        /// at every wall box and disc finds.
        #[test]
        fn the_scan_finds_what_every_ray_cast_finds(
            side in 0.14f64..0.6,
            shift in (-0.2f64..0.2, -0.2f64..0.2),
            discs in prop::collection::vec((-0.3f64..0.3, -0.3f64..0.3, 0.005f64..0.15), 0..6),
        ) {
            // The arena's interior holds the robot's body (radius 0.064
            // around (0.0035, 0)); walls 2 cm thick overlap at the corners.
            let h = 0.5 * side;
            let (cx, cy) = (shift.0.clamp(-h + 0.07, h - 0.07), shift.1.clamp(-h + 0.07, h - 0.07));
            let (x0, y0, x1, y1) = (cx - h, cy - h, cx + h, cy + h);
            let t = 0.02;
            let walls = [
                geometry::Shape::rectangle([cx, y1 + 0.5 * t], [h + t, 0.5 * t], 0.0),
                geometry::Shape::rectangle([cx, y0 - 0.5 * t], [h + t, 0.5 * t], 0.0),
                geometry::Shape::rectangle([x1 + 0.5 * t, cy], [0.5 * t, h + t], 0.0),
                geometry::Shape::rectangle([x0 - 0.5 * t, cy], [0.5 * t, h + t], 0.0),
            ];
            let faces = [([0.0, 1.0], y1), ([0.0, -1.0], -y0), ([1.0, 0.0], x1), ([-1.0, 0.0], -x0)];
            let rig = Rig::new();
            let mut shapes = walls.to_vec();
            let mut targets: Vec<Target> =
                faces.iter().map(|&(normal, offset)| Target::Face { normal, offset }).collect();
            for &(x, y, r) in &discs {
                shapes.push(geometry::Shape::circle([x, y], r));
                targets.push(Target::Disc { centre: [x, y], radius: r });
            }
            let scanned = rig.scan(&targets);
            let reference = brute_force(&rig, &shapes);
            for s in 0..protocol::IR_SENSORS {
                match (scanned[s], reference[s]) {
                    (Some(a), Some(b)) => prop_assert!((a - b).abs() < 1e-12, "sensor {s}: {a} against {b}"),
                    (None, None) => {}
                    (a, b) => prop_assert!(false, "sensor {s}: {a:?} against {b:?}"),
                }
            }
        }

        /// What `reading` skips reads 0 the long way too, and just above
        /// the cut it does not.
        #[test]
        fn raw_values_below_the_cut_read_zero(f in 0.0f64..1.0) {
            prop_assert_eq!(normalize(invert_response(f * RAW_BEYOND_RANGE)), 0.0);
            prop_assert!(normalize(invert_response(RAW_BEYOND_RANGE * (1.0 + 1e-6 + f))) > 0.0);
        }

        #[test]
        fn inversion_undoes_the_response(d in 0.0f64..0.4455) {
            let (raw, _) = raw_response(d);
            prop_assert!((invert_response(raw) - d).abs() < 1e-9);
        }
    }
}
