//! Everything that can go wrong when building or running a world.

/// Why an environment, a configuration or a layout was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ArenaError {
    #[error("unknown preset '{name}' (known presets: {known})")]
    UnknownPreset { name: String, known: String },
    #[error("invalid preset '{preset}': {problem}")]
    InvalidPreset { preset: String, problem: String },
    #[error("environment file does not parse: {0}")]
    Toml(String),
    #[error(
        "arena file {path} was not read: the experiment's loader reads arena files (the arena library does no I/O)"
    )]
    UnreadFile { path: String },
    #[error("environment '{name}': {problem}")]
    InvalidEnvironment { name: String, problem: String },
    #[error("invalid world configuration: {field} {problem}")]
    InvalidConfig { field: &'static str, problem: String },
    #[error(
        "cannot place the layout of '{environment}' without overlap: {obstacles} obstacles and {robots} robots \
         occupy {occupied:.3} m^2 of {free:.3} m^2 of free space (density {density:.2}); {}",
        placement_failure(*.attempts)
    )]
    Placement {
        environment: String,
        obstacles: usize,
        robots: usize,
        /// Footprint of the obstacles and robots to place, m^2.
        occupied: f64,
        /// Free area of the arena (interior minus fixtures), m^2.
        free: f64,
        /// occupied / free.
        density: f64,
        /// Layouts tried; 0 when the density exceeds that of the densest
        /// packing of discs, so that no attempt could succeed.
        attempts: usize,
    },
}

fn placement_failure(attempts: usize) -> String {
    if attempts == 0 {
        "denser than discs can be packed".to_string()
    } else {
        format!("no layout found in {attempts} attempts")
    }
}
