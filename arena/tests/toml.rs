//! Environments in TOML: presets round-trip, the shipped files are the
//! presets, and malformed files say what is wrong.

use arena::environment::FIXED_PRESETS;
use arena::{ArenaError, Bounds, Environment, Fixture, Start};

fn presets_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets")
}

#[test]
fn every_preset_round_trips_through_toml() {
    let names = FIXED_PRESETS.iter().map(|s| s.to_string()).chain(["square:3.5".into(), "cylinders-2m:9".into()]);
    for name in names {
        let env = Environment::preset(&name).unwrap();
        let text = env.to_toml();
        let back = Environment::from_toml(&text).unwrap_or_else(|e| panic!("{name}: {e}\n{text}"));
        assert_eq!(back, env, "{name}:\n{text}");
    }
}

/// The files in arena/presets/ are the built-in presets. Run with
/// `ARENA_WRITE_PRESETS=1` to regenerate them after changing a preset.
#[test]
fn shipped_preset_files_match_the_presets() {
    let dir = presets_dir();
    for name in FIXED_PRESETS {
        let env = Environment::preset(name).unwrap();
        let path = dir.join(format!("{name}.toml"));
        if std::env::var_os("ARENA_WRITE_PRESETS").is_some() {
            let header = format!(
                "# {}\n# Built-in preset '{name}'; load with `--arena {name}` or this file.\n\n",
                env.description
            );
            std::fs::write(&path, header + &env.to_toml()).unwrap();
        }
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(Environment::from_toml(&text).unwrap(), env, "{}", path.display());
    }
}

#[test]
fn every_file_in_presets_loads_and_places() {
    let mut count = 0;
    for entry in std::fs::read_dir(presets_dir()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            let text = std::fs::read_to_string(&path).unwrap();
            let env = Environment::from_toml(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let robots = env.robots;
            arena::World::new(arena::WorldConfig::new(env, robots), 1)
                .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            count += 1;
        }
    }
    assert!(count > FIXED_PRESETS.len(), "the presets and at least one example");
}

#[test]
fn a_hand_written_file_with_every_kind_of_fixture() {
    let text = r#"
        name = "workshop"
        robots = 3

        [bounds]
        kind = "rectangle"
        width = 3.0
        height = 1.5

        [start]
        kind = "uniform"

        [[fixtures]]
        kind = "wall"
        from = [0.0, -0.75]
        to = [0.0, 0.2]

        [[fixtures]]
        kind = "rectangle"
        centre = [1.0, 0.3]
        size = [0.3, 0.2]
        angle_degrees = 30.0

        [[fixtures]]
        kind = "cylinder"
        centre = [-1.0, 0.0]
        diameter = 0.25

        [[cylinders]]
        count = 10
        diameter = 0.05
    "#;
    let env = Environment::from_toml(text).unwrap();
    assert_eq!(env.bounds, Bounds::Rectangle { width: 3.0, height: 1.5 });
    assert_eq!(env.start, Start::Uniform);
    assert_eq!(env.robots, 3);
    assert!(
        matches!(env.fixtures[0], Fixture::Wall { thickness, .. } if thickness == arena::environment::WALL_THICKNESS)
    );
    assert_eq!(env.random_cylinders(), 10);
    assert_eq!(Environment::from_toml(&env.to_toml()).unwrap(), env);
}

fn toml_error(text: &str) -> String {
    match Environment::from_toml(text) {
        Err(e @ ArenaError::Toml(_)) => e.to_string(),
        other => panic!("expected a TOML error, got {other:?}"),
    }
}

fn invalid(text: &str) -> String {
    match Environment::from_toml(text) {
        Err(e @ ArenaError::InvalidEnvironment { .. }) => e.to_string(),
        other => panic!("expected an invalid environment, got {other:?}"),
    }
}

#[test]
fn malformed_files_name_the_field_or_problem() {
    let e = toml_error("name = \"a\"\n[bounds]\nkind = \"square\"\n");
    assert!(e.contains("side"), "{e}");
    let e = toml_error("name = \"a\"\n[bounds]\nkind = \"square\"\nside = \"two\"\n");
    assert!(e.contains("side") && e.contains("two"), "{e}");
    let e = toml_error("name = \"a\"\n[bounds]\nkind = \"square\"\nside = 2.0\nsidee = 3.0\n");
    assert!(e.contains("sidee"), "{e}");
    let e = toml_error("name = \"a\"\nrobts = 4\n[bounds]\nkind = \"square\"\nside = 2.0\n");
    assert!(e.contains("robts"), "{e}");
    let e = toml_error("name = \"a\"\n[bounds]\nkind = \"circle\"\nside = 2.0\n");
    assert!(e.contains("circle"), "{e}");
    let e = toml_error("[bounds]\nkind = \"square\"\nside = 2.0\n");
    assert!(e.contains("name"), "{e}");
    let e = toml_error("name = \"a\"\n[bounds\nkind = \"square\"\n");
    assert!(e.contains("line"), "{e}");
}

#[test]
fn invalid_values_name_the_environment_and_field() {
    let e = invalid("name = \"tiny\"\n[bounds]\nkind = \"square\"\nside = 0.2\n");
    assert!(e.contains("'tiny'") && e.contains("bounds.side") && e.contains("0.2"), "{e}");
    let e =
        invalid("name = \"neg\"\n[bounds]\nkind = \"square\"\nside = 2.0\n[[cylinders]]\ncount = 3\ndiameter = -0.1\n");
    assert!(e.contains("cylinders[0].diameter") && e.contains("-0.1"), "{e}");
    let e = invalid("name = \"open\"\n[bounds]\nkind = \"unbounded\"\n");
    assert!(e.contains("uniform"), "{e}");
    let e = invalid("name = \"packed\"\n[bounds]\nkind = \"unbounded\"\n[start]\nkind = \"lattice\"\nspacing = 0.1\n");
    assert!(e.contains("start.spacing"), "{e}");
}
