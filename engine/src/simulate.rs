//! Fixed controllers in a world, without learning: what `swarm sim` runs,
//! and how a learnt controller is replayed (`swarm sim --weights`).

use agent::controllers::Controller;
use arena::{RobotStatus, World};
use protocol::{WheelCommand, WheelSpeeds};

use crate::inprocess::Observer;

/// Runs `steps` control steps of `world`, robot i driven by
/// `controllers[i]` (robots that are not active stand still and their
/// controllers are not asked). Every observer sees every step, before it is
/// applied.
pub fn run(
    world: &mut World,
    controllers: &mut [Box<dyn Controller>],
    steps: u64,
    observers: &mut [&mut dyn Observer],
) {
    let robots = world.robot_count();
    assert_eq!(controllers.len(), robots, "one controller per robot");
    let watched = observers.iter().any(|o| o.wants_steps());
    let mut commands = vec![WheelSpeeds::default(); robots];
    let mut wheel_commands = Vec::with_capacity(robots);
    for _ in 0..steps {
        let readings = world.sense_all();
        wheel_commands.clear();
        for (i, reading) in readings.iter().enumerate() {
            let speeds = if world.truth().robots[i].status == RobotStatus::Active {
                controllers[i].step(reading)
            } else {
                Default::default()
            };
            commands[i] = speeds;
            wheel_commands.push(WheelCommand {
                robot: reading.robot,
                round: world.truth().round,
                step: reading.step,
                speeds,
            });
        }
        if watched {
            for o in observers.iter_mut().filter(|o| o.wants_steps()) {
                o.step(world.truth(), &readings, &wheel_commands);
            }
        }
        world.step(&commands);
    }
}
