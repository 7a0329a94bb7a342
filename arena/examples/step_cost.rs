//! The cost of a control step under a motor model, for instruction counts
//! (`valgrind --tool=callgrind` or `perf stat -e instructions`), which are
//! steady on a noisy machine where wall-clock benchmarks are not:
//!
//! `cargo run --release -p arena --example step_cost -- MODEL ROBOTS STEPS`
//!
//! MODEL is `ideal`, `torque-limited` or `first-order`. The robots run an
//! obstacle avoider among 15 cylinders in 2 x 2 m, re-placed every 1000
//! steps; the program prints the steps run and a checksum of the poses.

use arena::{Environment, MotorConfig, MotorModel, World, WorldConfig};
use protocol::WheelSpeeds;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let model = match args.get(1).map(String::as_str).unwrap_or("torque-limited") {
        "ideal" => MotorModel::Ideal,
        "torque-limited" => MotorModel::TorqueLimited,
        "first-order" => MotorModel::FirstOrder,
        other => panic!("unknown motor model '{other}'"),
    };
    let robots: usize = args.get(2).map_or(4, |a| a.parse().expect("ROBOTS is a number"));
    let steps: u64 = args.get(3).map_or(100_000, |a| a.parse().expect("STEPS is a number"));
    let mut config = WorldConfig::new(Environment::preset("cylinders-2m:15").unwrap(), robots);
    config.motors = MotorConfig { model, ..MotorConfig::default() };
    let mut world = World::new(config, 1).unwrap();
    let mut commands = vec![WheelSpeeds::default(); robots];
    let mut checksum = 0.0;
    for k in 0..steps {
        if k % 1000 == 0 {
            world.reset(k / 1000).unwrap();
        }
        for (c, r) in commands.iter_mut().zip(world.sense_all()) {
            let left = r.ir[1] + r.ir[2] + r.ir[3];
            let right = r.ir[4] + r.ir[5] + r.ir[6];
            *c = WheelSpeeds::new(1.0 - 1.2 * right + 0.2 * left, 1.0 - 1.2 * left + 0.2 * right);
        }
        world.step(&commands);
        checksum += world.truth().robots[0].pose.x;
    }
    println!("{steps} steps of {robots} robots, checksum {checksum:.6}");
}
