//! Environments: the arenas of the thesis as named presets, and the same
//! description in TOML files (see `arena/presets/`).
//!
//! An environment says what is fixed (bounding walls, fixtures such as the
//! corridor's inner block), what is re-drawn before every evaluation
//! (groups of cylinders, section 4.2) and how robots start (uniformly at
//! random, or on a lattice for flocking, section 9.1.3). Coordinates are
//! metres with the origin at the arena's centre.
//!
//! ```toml
//! name = "corridor"
//! description = "2 x 2 m arena with a 1.5 x 1.5 m inner block"
//! robots = 4
//!
//! [bounds]
//! kind = "square"
//! side = 2.0
//!
//! [[fixtures]]
//! kind = "rectangle"
//! centre = [0.0, 0.0]
//! size = [1.5, 1.5]
//! ```

use serde::{Deserialize, Serialize};

use crate::ArenaError;
use crate::geometry::Shape;
use crate::robot::{BODY_DIAMETER, BODY_RADIUS};

/// Smallest and largest side of a bounded arena, metres (the thesis' real
/// arena adjusts from 0.7 to 3 m, section 3.2; simulation goes further).
pub const MIN_SIDE: f64 = 0.4;
pub const MAX_SIDE: f64 = 20.0;

/// Thickness of the bounding walls, metres. They lie outside the arena's
/// interior, so it does not change the free space.
pub const WALL_THICKNESS: f64 = 0.02;

/// A complete description of an arena.
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    /// Name reported in errors and logs (the preset name for presets).
    pub name: String,
    /// One line saying what the arena is and where the thesis uses it.
    #[serde(default)]
    pub description: String,
    /// Number of robots the thesis used in this arena; a default for
    /// launchers, the world takes its own count from
    /// [`WorldConfig`](crate::WorldConfig).
    #[serde(default = "default_robots")]
    pub robots: usize,
    /// Whether the controllers used here need the range and bearing board
    /// (flocking); the default of [`WorldConfig::range_and_bearing`](crate::WorldConfig).
    #[serde(default)]
    pub range_and_bearing: bool,
    /// The bounding walls, if any.
    pub bounds: Bounds,
    /// How robots are placed before each evaluation.
    #[serde(default)]
    pub start: Start,
    /// Fixed obstacles, never moved.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub fixtures: Vec<Fixture>,
    /// Cylinders placed at random, without overlap, before each evaluation
    /// (or once, with [`WorldConfig::fixed_layout`](crate::WorldConfig)).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cylinders: Vec<CylinderGroup>,
}

fn default_robots() -> usize {
    4
}

/// The bounding walls of an arena, centred on the origin.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(try_from = "RawShape", into = "RawShape")]
pub enum Bounds {
    /// A square of `side` metres.
    Square { side: f64 },
    /// A rectangle of `width` (x) by `height` (y) metres.
    Rectangle { width: f64, height: f64 },
    /// No walls (the flocking arena, section 9.1.3).
    Unbounded,
}

/// How robots are placed before an evaluation.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq, Default)]
#[serde(try_from = "RawShape", into = "RawShape")]
pub enum Start {
    /// Uniformly at random in the free space, with uniform headings, not
    /// overlapping walls, obstacles or each other (section 4.2).
    #[default]
    Uniform,
    /// On a square lattice of `spacing` metres between neighbouring centres,
    /// as close to a square as the number of robots allows, centred on the
    /// arena, with uniform headings. Four robots make the square of side two
    /// robot diameters of section 9.1.3.
    Lattice { spacing: f64 },
}

/// A fixed obstacle.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(try_from = "RawShape", into = "RawShape")]
pub enum Fixture {
    /// A cylinder of `diameter` metres at `centre`.
    Cylinder { centre: [f64; 2], diameter: f64 },
    /// A straight wall from `from` to `to`, `thickness` metres thick
    /// (default [`WALL_THICKNESS`]).
    Wall { from: [f64; 2], to: [f64; 2], thickness: f64 },
    /// A solid rectangle of `size` (x, y) metres at `centre`, rotated by
    /// `angle_degrees` counter-clockwise.
    Rectangle { centre: [f64; 2], size: [f64; 2], angle_degrees: f64 },
}

/// The TOML form of [`Bounds`], [`Start`] and [`Fixture`]: a `kind` and the
/// fields that kind takes. Deserialising through a plain struct (rather than
/// serde's internally tagged enums, which buffer their input) keeps the
/// position and name of a bad field in TOML errors.
#[derive(Serialize, Deserialize, Clone, Debug, Default)]
#[serde(deny_unknown_fields)]
struct RawShape {
    kind: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    side: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    width: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    height: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    spacing: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    centre: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    diameter: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    from: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    to: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    thickness: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    size: Option<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angle_degrees: Option<f64>,
}

impl RawShape {
    fn new(kind: &str) -> RawShape {
        RawShape { kind: kind.to_string(), ..RawShape::default() }
    }

    /// Names of the fields that are set.
    fn present(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        let mut f = |name, set: bool| {
            if set {
                v.push(name)
            }
        };
        f("side", self.side.is_some());
        f("width", self.width.is_some());
        f("height", self.height.is_some());
        f("spacing", self.spacing.is_some());
        f("centre", self.centre.is_some());
        f("diameter", self.diameter.is_some());
        f("from", self.from.is_some());
        f("to", self.to.is_some());
        f("thickness", self.thickness.is_some());
        f("size", self.size.is_some());
        f("angle_degrees", self.angle_degrees.is_some());
        v
    }

    /// Refuses fields that `what` of this kind does not take.
    fn only(&self, what: &str, allowed: &[&str]) -> Result<(), String> {
        match self.present().into_iter().find(|f| !allowed.contains(f)) {
            Some(f) => Err(format!(
                "{what} of kind '{}' takes {}, not '{f}'",
                self.kind,
                if allowed.is_empty() { "no other field".to_string() } else { allowed.join(", ") }
            )),
            None => Ok(()),
        }
    }

    fn need<T>(&self, what: &str, field: &str, value: Option<T>) -> Result<T, String> {
        value.ok_or_else(|| format!("{what} of kind '{}' needs field '{field}'", self.kind))
    }

    fn unknown(&self, what: &str, kinds: &str) -> String {
        format!("unknown {what} kind '{}', expected one of {kinds}", self.kind)
    }
}

impl TryFrom<RawShape> for Bounds {
    type Error = String;
    fn try_from(r: RawShape) -> Result<Self, String> {
        let w = "bounds";
        match r.kind.as_str() {
            "square" => {
                r.only(w, &["side"])?;
                Ok(Bounds::Square { side: r.need(w, "side", r.side)? })
            }
            "rectangle" => {
                r.only(w, &["width", "height"])?;
                Ok(Bounds::Rectangle { width: r.need(w, "width", r.width)?, height: r.need(w, "height", r.height)? })
            }
            "unbounded" => {
                r.only(w, &[])?;
                Ok(Bounds::Unbounded)
            }
            _ => Err(r.unknown(w, "square, rectangle, unbounded")),
        }
    }
}

impl From<Bounds> for RawShape {
    fn from(b: Bounds) -> RawShape {
        match b {
            Bounds::Square { side } => RawShape { side: Some(side), ..RawShape::new("square") },
            Bounds::Rectangle { width, height } => {
                RawShape { width: Some(width), height: Some(height), ..RawShape::new("rectangle") }
            }
            Bounds::Unbounded => RawShape::new("unbounded"),
        }
    }
}

impl TryFrom<RawShape> for Start {
    type Error = String;
    fn try_from(r: RawShape) -> Result<Self, String> {
        let w = "start";
        match r.kind.as_str() {
            "uniform" => {
                r.only(w, &[])?;
                Ok(Start::Uniform)
            }
            "lattice" => {
                r.only(w, &["spacing"])?;
                Ok(Start::Lattice { spacing: r.need(w, "spacing", r.spacing)? })
            }
            _ => Err(r.unknown(w, "uniform, lattice")),
        }
    }
}

impl From<Start> for RawShape {
    fn from(s: Start) -> RawShape {
        match s {
            Start::Uniform => RawShape::new("uniform"),
            Start::Lattice { spacing } => RawShape { spacing: Some(spacing), ..RawShape::new("lattice") },
        }
    }
}

impl TryFrom<RawShape> for Fixture {
    type Error = String;
    fn try_from(r: RawShape) -> Result<Self, String> {
        let w = "fixture";
        match r.kind.as_str() {
            "cylinder" => {
                r.only(w, &["centre", "diameter"])?;
                Ok(Fixture::Cylinder {
                    centre: r.need(w, "centre", r.centre)?,
                    diameter: r.need(w, "diameter", r.diameter)?,
                })
            }
            "wall" => {
                r.only(w, &["from", "to", "thickness"])?;
                Ok(Fixture::Wall {
                    from: r.need(w, "from", r.from)?,
                    to: r.need(w, "to", r.to)?,
                    thickness: r.thickness.unwrap_or(WALL_THICKNESS),
                })
            }
            "rectangle" => {
                r.only(w, &["centre", "size", "angle_degrees"])?;
                Ok(Fixture::Rectangle {
                    centre: r.need(w, "centre", r.centre)?,
                    size: r.need(w, "size", r.size)?,
                    angle_degrees: r.angle_degrees.unwrap_or(0.0),
                })
            }
            _ => Err(r.unknown(w, "cylinder, wall, rectangle")),
        }
    }
}

impl From<Fixture> for RawShape {
    fn from(f: Fixture) -> RawShape {
        match f {
            Fixture::Cylinder { centre, diameter } => {
                RawShape { centre: Some(centre), diameter: Some(diameter), ..RawShape::new("cylinder") }
            }
            Fixture::Wall { from, to, thickness } => {
                RawShape { from: Some(from), to: Some(to), thickness: Some(thickness), ..RawShape::new("wall") }
            }
            Fixture::Rectangle { centre, size, angle_degrees } => RawShape {
                centre: Some(centre),
                size: Some(size),
                angle_degrees: Some(angle_degrees),
                ..RawShape::new("rectangle")
            },
        }
    }
}

/// `count` cylinders of `diameter` metres, placed at random.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CylinderGroup {
    pub count: usize,
    pub diameter: f64,
}

/// A preset's name and what it is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PresetInfo {
    /// Name as accepted by [`Environment::preset`]; parametric presets show
    /// their parameter in capitals (`square:SIDE`).
    pub name: &'static str,
    pub description: &'static str,
}

/// Every preset, with a one-line description.
pub fn presets() -> Vec<PresetInfo> {
    let p = |name, description| PresetInfo { name, description };
    vec![
        p("square-1m", "empty 1 x 1 m square arena (chapter 5, obstacle avoidance with 1 to 8 robots)"),
        p("square-2m", "empty 2 x 2 m square arena (section 6.1 environment 1, section 7.1.2)"),
        p("square:SIDE", "empty square arena of SIDE metres, 0.4 to 20 (e.g. square:3.5)"),
        p("medium-cylinders", "2 x 2 m arena with 20 cylinders of 10 cm placed at random (section 6.1 environment 2)"),
        p("small-cylinders", "2 x 2 m arena with 40 cylinders of 2 cm placed at random (section 6.1 environment 3)"),
        p(
            "corridor",
            "2 x 2 m arena around a 1.5 x 1.5 m inner block: a continuous corridor 25 cm wide (section 6.1 environment 4)",
        ),
        p(
            "mixed-cylinders",
            "2 x 2 m arena with 5 cylinders of 25 cm and 15 of 10 cm placed at random (section 7.1.2)",
        ),
        p("cylinders-2m:N", "2 x 2 m arena with N cylinders of 10 cm placed at random, N from 0 to 15 (section 11.3)"),
        p(
            "flocking",
            "unbounded arena, robots start on a square of side two robot diameters with random headings, range and bearing on (section 9.1.3)",
        ),
    ]
}

/// The fixed presets, which `arena/presets/*.toml` mirror.
pub const FIXED_PRESETS: [&str; 7] =
    ["square-1m", "square-2m", "medium-cylinders", "small-cylinders", "corridor", "mixed-cylinders", "flocking"];

/// Largest N of `cylinders-2m:N` (section 11.3 goes from 0 to 15).
pub const MAX_CYLINDERS_2M: usize = 15;

fn description_of(name: &str) -> String {
    presets().into_iter().find(|p| p.name == name).map(|p| p.description.to_string()).unwrap_or_default()
}

impl Environment {
    /// An empty bounded arena.
    fn bounded(name: &str, bounds: Bounds, description: String) -> Environment {
        Environment {
            name: name.to_string(),
            description,
            robots: default_robots(),
            range_and_bearing: false,
            bounds,
            start: Start::Uniform,
            fixtures: vec![],
            cylinders: vec![],
        }
    }

    /// An empty square arena of `side` metres, named `square:SIDE` (or
    /// `square-1m` / `square-2m` for the thesis' two sizes).
    pub fn square(side: f64) -> Result<Environment, ArenaError> {
        let (name, description) = if side == 1.0 {
            ("square-1m".to_string(), description_of("square-1m"))
        } else if side == 2.0 {
            ("square-2m".to_string(), description_of("square-2m"))
        } else {
            (format!("square:{side}"), format!("empty {side} x {side} m square arena"))
        };
        let env = Environment::bounded(&name, Bounds::Square { side }, description);
        env.validate()?;
        Ok(env)
    }

    /// The 2 x 2 m arena with `count` cylinders of 10 cm (section 11.3).
    pub fn cylinders_2m(count: usize) -> Result<Environment, ArenaError> {
        let name = format!("cylinders-2m:{count}");
        if count > MAX_CYLINDERS_2M {
            return Err(ArenaError::InvalidPreset {
                preset: name,
                problem: format!("N must be in 0..={MAX_CYLINDERS_2M}, got {count}"),
            });
        }
        let mut env = Environment::bounded(
            &name,
            Bounds::Square { side: 2.0 },
            format!("2 x 2 m arena with {count} cylinders of 10 cm placed at random (section 11.3)"),
        );
        if count > 0 {
            env.cylinders.push(CylinderGroup { count, diameter: 0.10 });
        }
        Ok(env)
    }

    /// A preset by name (see [`presets`]).
    pub fn preset(name: &str) -> Result<Environment, ArenaError> {
        let two = Bounds::Square { side: 2.0 };
        let with = |cylinders: Vec<CylinderGroup>| {
            let mut env = Environment::bounded(name, two, description_of(name));
            env.cylinders = cylinders;
            env
        };
        let group = |count, diameter| CylinderGroup { count, diameter };
        Ok(match name {
            "square-1m" => Environment::square(1.0)?,
            "square-2m" => Environment::square(2.0)?,
            "medium-cylinders" => with(vec![group(20, 0.10)]),
            "small-cylinders" => with(vec![group(40, 0.02)]),
            "mixed-cylinders" => with(vec![group(5, 0.25), group(15, 0.10)]),
            "corridor" => {
                // Section 6.1: "an inner wall of 1.5 m creating a continuous
                // corridor of 25 cm width" in the 2 x 2 m arena: a 1.5 m
                // square block leaves (2 - 1.5) / 2 = 25 cm all around, and
                // the robots turn 90 degrees into each following leg
                // (section 6.2).
                let mut env = with(vec![]);
                env.fixtures.push(Fixture::Rectangle { centre: [0.0, 0.0], size: [1.5, 1.5], angle_degrees: 0.0 });
                env
            }
            "flocking" => Environment {
                name: name.to_string(),
                description: description_of(name),
                robots: 4,
                range_and_bearing: true,
                bounds: Bounds::Unbounded,
                start: Start::Lattice { spacing: 2.0 * BODY_DIAMETER },
                fixtures: vec![],
                cylinders: vec![],
            },
            _ => {
                if let Some(side) = name.strip_prefix("square:") {
                    let side: f64 = side.parse().map_err(|_| ArenaError::InvalidPreset {
                        preset: name.to_string(),
                        problem: format!("side '{side}' is not a number of metres"),
                    })?;
                    if !(MIN_SIDE..=MAX_SIDE).contains(&side) {
                        return Err(ArenaError::InvalidPreset {
                            preset: name.to_string(),
                            problem: format!("side {side} m is outside {MIN_SIDE}..={MAX_SIDE}"),
                        });
                    }
                    return Environment::square(side);
                }
                if let Some(count) = name.strip_prefix("cylinders-2m:") {
                    let count: usize = count.parse().map_err(|_| ArenaError::InvalidPreset {
                        preset: name.to_string(),
                        problem: format!("N '{count}' is not a whole number"),
                    })?;
                    return Environment::cylinders_2m(count);
                }
                let known: Vec<_> = presets().iter().map(|p| p.name).collect();
                return Err(ArenaError::UnknownPreset { name: name.to_string(), known: known.join(", ") });
            }
        })
    }

    /// Parses and validates an environment from TOML text.
    pub fn from_toml(text: &str) -> Result<Environment, ArenaError> {
        let env: Environment = toml::from_str(text).map_err(|e| ArenaError::Toml(e.to_string()))?;
        env.validate()?;
        Ok(env)
    }

    /// The environment as TOML, which [`from_toml`](Self::from_toml) reads
    /// back to an equal environment.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("environments are plain data and always serialise")
    }

    fn invalid(&self, problem: String) -> ArenaError {
        ArenaError::InvalidEnvironment { name: self.name.clone(), problem }
    }

    /// Checks that the description makes sense: sizes finite and positive,
    /// bounded sides within [`MIN_SIDE`]..=[`MAX_SIDE`], random cylinders and
    /// uniform starts only in bounded arenas.
    pub fn validate(&self) -> Result<(), ArenaError> {
        let positive = |what: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(self.invalid(format!("{what} is {v}, must be positive")))
            }
        };
        let finite = |what: &str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(self.invalid(format!("{what} {v:?} is not finite")))
            }
        };
        if self.name.trim().is_empty() {
            return Err(self.invalid("name is empty".to_string()));
        }
        if self.robots > protocol::MAX_ROBOTS {
            return Err(self.invalid(format!("robots is {}, more than {}", self.robots, protocol::MAX_ROBOTS)));
        }
        let side = |what: &str, v: f64| {
            if v.is_finite() && (MIN_SIDE..=MAX_SIDE).contains(&v) {
                Ok(())
            } else {
                Err(self.invalid(format!("bounds.{what} is {v} m, must be in {MIN_SIDE}..={MAX_SIDE}")))
            }
        };
        match self.bounds {
            Bounds::Square { side: s } => side("side", s)?,
            Bounds::Rectangle { width, height } => {
                side("width", width)?;
                side("height", height)?;
            }
            Bounds::Unbounded => {
                if self.start == Start::Uniform {
                    return Err(
                        self.invalid("start 'uniform' needs bounds: use a lattice in an unbounded arena".into())
                    );
                }
                if self.cylinders.iter().any(|g| g.count > 0) {
                    return Err(self.invalid("random cylinders need bounds to be placed in".into()));
                }
            }
        }
        if let Start::Lattice { spacing } = self.start {
            positive("start.spacing", spacing)?;
            if spacing <= 2.0 * BODY_RADIUS {
                return Err(self.invalid(format!(
                    "start.spacing is {spacing} m, robots of {} m would overlap",
                    2.0 * BODY_RADIUS
                )));
            }
        }
        for (i, f) in self.fixtures.iter().enumerate() {
            match *f {
                Fixture::Cylinder { centre, diameter } => {
                    finite(&format!("fixtures[{i}].centre"), &centre)?;
                    positive(&format!("fixtures[{i}].diameter"), diameter)?;
                }
                Fixture::Wall { from, to, thickness } => {
                    finite(&format!("fixtures[{i}].from"), &from)?;
                    finite(&format!("fixtures[{i}].to"), &to)?;
                    positive(&format!("fixtures[{i}].thickness"), thickness)?;
                    positive(&format!("fixtures[{i}] length"), (to[0] - from[0]).hypot(to[1] - from[1]))?;
                }
                Fixture::Rectangle { centre, size, angle_degrees } => {
                    finite(&format!("fixtures[{i}].centre"), &centre)?;
                    positive(&format!("fixtures[{i}].size[0]"), size[0])?;
                    positive(&format!("fixtures[{i}].size[1]"), size[1])?;
                    finite(&format!("fixtures[{i}].angle_degrees"), &[angle_degrees])?;
                }
            }
        }
        for (i, g) in self.cylinders.iter().enumerate() {
            positive(&format!("cylinders[{i}].diameter"), g.diameter)?;
            if g.count > 100_000 {
                return Err(self.invalid(format!("cylinders[{i}].count is {}, too many", g.count)));
            }
        }
        Ok(())
    }

    /// The free interior (min x, min y, max x, max y), `None` if unbounded.
    pub fn interior(&self) -> Option<[f64; 4]> {
        let (w, h) = match self.bounds {
            Bounds::Square { side } => (side, side),
            Bounds::Rectangle { width, height } => (width, height),
            Bounds::Unbounded => return None,
        };
        Some([-0.5 * w, -0.5 * h, 0.5 * w, 0.5 * h])
    }

    /// Fixed geometry: the bounding walls (outside the interior) and the
    /// fixtures.
    pub(crate) fn fixed_shapes(&self) -> Vec<Shape> {
        let mut shapes = Vec::new();
        if let Some([x0, y0, x1, y1]) = self.interior() {
            let t = WALL_THICKNESS;
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let (hw, hh) = (0.5 * (x1 - x0) + t, 0.5 * (y1 - y0) + t);
            shapes.push(Shape::rectangle([cx, y1 + 0.5 * t], [hw, 0.5 * t], 0.0));
            shapes.push(Shape::rectangle([cx, y0 - 0.5 * t], [hw, 0.5 * t], 0.0));
            shapes.push(Shape::rectangle([x1 + 0.5 * t, cy], [0.5 * t, hh], 0.0));
            shapes.push(Shape::rectangle([x0 - 0.5 * t, cy], [0.5 * t, hh], 0.0));
        }
        for f in &self.fixtures {
            shapes.push(match *f {
                Fixture::Cylinder { centre, diameter } => Shape::circle(centre, 0.5 * diameter),
                Fixture::Wall { from, to, thickness } => Shape::wall(from, to, thickness),
                Fixture::Rectangle { centre, size, angle_degrees } => {
                    Shape::rectangle(centre, [0.5 * size[0], 0.5 * size[1]], angle_degrees.to_radians())
                }
            });
        }
        shapes
    }

    /// Number of cylinders placed at random.
    pub fn random_cylinders(&self) -> usize {
        self.cylinders.iter().map(|g| g.count).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_listed_preset_resolves() {
        for p in presets() {
            let name = p.name.replace("SIDE", "3.5").replace(":N", ":7");
            let env = Environment::preset(&name).unwrap_or_else(|e| panic!("{name}: {e}"));
            env.validate().unwrap();
            assert_eq!(env.name, name);
            assert!(!env.description.is_empty(), "{name}");
        }
        assert_eq!(Environment::preset("square:3.5").unwrap().bounds, Bounds::Square { side: 3.5 });
        assert_eq!(Environment::preset("cylinders-2m:15").unwrap().random_cylinders(), 15);
        assert_eq!(Environment::preset("cylinders-2m:0").unwrap().random_cylinders(), 0);
        assert_eq!(Environment::preset("square:1").unwrap().name, "square-1m");
    }

    #[test]
    fn bad_presets_say_what_is_wrong() {
        let e = Environment::preset("sqare-1m").unwrap_err().to_string();
        assert!(e.contains("unknown preset 'sqare-1m'") && e.contains("square-2m"), "{e}");
        let e = Environment::preset("square:25").unwrap_err().to_string();
        assert!(e.contains("square:25") && e.contains("25"), "{e}");
        assert!(Environment::preset("square:0.3").is_err());
        assert!(Environment::preset("square:abc").unwrap_err().to_string().contains("abc"));
        let e = Environment::preset("cylinders-2m:16").unwrap_err().to_string();
        assert!(e.contains("16"), "{e}");
    }

    #[test]
    fn corridor_is_25_cm_wide_all_around() {
        let env = Environment::preset("corridor").unwrap();
        let [x0, _, x1, _] = env.interior().unwrap();
        let Fixture::Rectangle { size, .. } = env.fixtures[0] else { panic!() };
        assert!(((x1 - x0) - size[0] - 0.5).abs() < 1e-12);
        assert!((0.5 * (x1 - x0 - size[0]) - 0.25).abs() < 1e-12);
    }
}
