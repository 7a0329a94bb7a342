//! Instructions per robot-step of the world (sense and step, an obstacle
//! avoider deciding), for the workloads the speed targets name. Instruction
//! counts are steady on a noisy machine where wall-clock benchmarks are not.
//!
//! ```text
//! cargo run --release -p arena --example step_cost -- --callgrind [STEPS]
//! cargo run --release -p arena --example step_cost -- WORKLOAD [STEPS [MODEL]]
//! ```
//!
//! With `--callgrind` the program runs itself under `valgrind
//! --tool=callgrind` for every workload, twice (STEPS and 2 x STEPS control
//! steps, 2,000 by default), and prints the difference of the two totals per
//! robot-step: the cost of a step without the set-up. Otherwise it runs one
//! WORKLOAD (`square-1m`: 4 robots in the empty 1 m arena; `cylinders`: 4
//! robots among 15 cylinders in 2 x 2 m; `crowd`: 64 robots in the empty
//! 6 x 6 m arena; `pushers`: 4 robots among the 15 cylinders driving in
//! wide circles whatever they sense, so that they push against walls and
//! cylinders as learning controllers do early on, and the contact solver
//! runs) for STEPS steps (100,000 by default) under MODEL
//! (`torque-limited`, the default, `first-order` or `ideal`), re-placed
//! every 1,000 steps, and prints a checksum of the poses.

use std::process::Command;

use arena::{Environment, MotorConfig, MotorModel, World, WorldConfig};
use protocol::WheelSpeeds;

/// The workloads: name, arena preset, robots, whether the robots avoid
/// what they sense (otherwise they drive in circles into it).
const WORKLOADS: [(&str, &str, usize, bool); 4] = [
    ("square-1m", "square-1m", 4, true),
    ("cylinders", "cylinders-2m:15", 4, true),
    ("crowd", "square:6", 64, true),
    ("pushers", "cylinders-2m:15", 4, false),
];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("--callgrind") {
        let steps: u64 = args.get(2).map_or(2000, |a| a.parse().expect("STEPS is a number"));
        callgrind(&args[0], steps);
        return;
    }
    let name = args.get(1).map_or("cylinders", String::as_str);
    let steps: u64 = args.get(2).map_or(100_000, |a| a.parse().expect("STEPS is a number"));
    let model = match args.get(3).map_or("torque-limited", String::as_str) {
        "ideal" => MotorModel::Ideal,
        "torque-limited" => MotorModel::TorqueLimited,
        "first-order" => MotorModel::FirstOrder,
        other => panic!("unknown motor model '{other}'"),
    };
    let &(_, preset, robots, avoid) =
        WORKLOADS.iter().find(|w| w.0 == name).unwrap_or_else(|| panic!("unknown workload '{name}'"));
    let checksum = run(preset, robots, steps, model, avoid);
    println!("{steps} steps of {robots} robots in {preset}, checksum {checksum:.6}");
}

/// Runs `steps` control steps of `robots` robots in `preset` under the
/// avoider (or, without `avoid`, driving in circles); returns the sum of
/// robot 0's x over the steps.
fn run(preset: &str, robots: usize, steps: u64, model: MotorModel, avoid: bool) -> f64 {
    let mut config = WorldConfig::new(Environment::preset(preset).expect("a preset arena"), robots);
    config.motors = MotorConfig { model, ..MotorConfig::default() };
    let mut world = World::new(config, 1).expect("a world");
    let mut commands = vec![WheelSpeeds::default(); robots];
    let mut checksum = 0.0;
    for k in 0..steps {
        if k % 1000 == 0 {
            world.reset(k / 1000).expect("a layout");
        }
        for (i, c) in commands.iter_mut().enumerate() {
            let r = world.sense(i);
            let left = r.ir[1] + r.ir[2] + r.ir[3];
            let right = r.ir[4] + r.ir[5] + r.ir[6];
            *c = if avoid {
                WheelSpeeds::new(1.0 - 1.2 * right + 0.2 * left, 1.0 - 1.2 * left + 0.2 * right)
            } else {
                WheelSpeeds::new(1.0, 0.8)
            };
        }
        world.step(&commands);
        checksum += world.truth().robots[0].pose.x;
    }
    checksum
}

/// Every workload under callgrind at `steps` and `2 * steps`: instructions
/// per robot-step.
fn callgrind(me: &str, steps: u64) {
    println!("{:<10} {:>6} {:>16}", "workload", "robots", "instr/robot-step");
    for (name, _, robots, _) in WORKLOADS {
        let total = |n: u64| -> u64 {
            let out = std::env::temp_dir().join(format!("step_cost.{}.{name}.{n}.callgrind", std::process::id()));
            let status = Command::new("valgrind")
                .args(["--tool=callgrind", "--quiet"])
                .arg(format!("--callgrind-out-file={}", out.display()))
                .args([me, name, &n.to_string()])
                .stdout(std::process::Stdio::null())
                .status()
                .expect("run valgrind (apt-get install valgrind)");
            assert!(status.success(), "valgrind failed: {status}");
            let text = std::fs::read_to_string(&out).expect("read the callgrind output");
            let _ = std::fs::remove_file(&out);
            text.lines()
                .find_map(|l| l.strip_prefix("totals:").or_else(|| l.strip_prefix("summary:")))
                .and_then(|v| v.split_whitespace().next()?.parse().ok())
                .expect("a totals line in the callgrind output")
        };
        let (one, two) = (total(steps), total(2 * steps));
        let per = two.saturating_sub(one) as f64 / (steps * robots as u64) as f64;
        println!("{name:<10} {robots:>6} {per:>16.0}");
    }
}
