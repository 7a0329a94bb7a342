//! Motor dynamics in the world: wheels cannot teleport from one speed to
//! another (`arena::motor`), and what the encoders report is what the
//! wheels did.

use arena::robot::{CONTROL_STEP, MAX_WHEEL_SPEED};
use arena::{Environment, MotorConfig, NoiseConfig, World, WorldConfig};
use protocol::{Pose, WheelSpeeds};

/// One robot in the middle of an empty 4 m arena, facing +x, no noise.
fn world(motors: MotorConfig, step_seconds: f64) -> World {
    let mut config = WorldConfig::new(Environment::preset("square:4").unwrap(), 1);
    config.noise = NoiseConfig::none();
    config.motors = motors;
    config.step_seconds = step_seconds;
    let mut w = World::new(config, 1).unwrap();
    w.teleport(0, Pose { x: 0.0, y: 0.0, theta: 0.0 });
    w
}

/// Steps of 1 ms until the wheels' actual speed reaches `fraction` of the
/// full-speed command, from rest; the elapsed time in seconds.
fn time_to_reach(motors: MotorConfig, fraction: f64) -> f64 {
    let dt = 0.0005;
    let mut w = world(motors, dt);
    for k in 1..2000 {
        w.step(&[WheelSpeeds::new(1.0, 1.0)]);
        if w.truth().robots[0].wheel_speeds.left >= fraction {
            return k as f64 * dt;
        }
    }
    panic!("never reached {fraction} of full speed");
}

#[test]
fn a_step_command_reaches_full_speed_when_the_model_says() {
    let motors = MotorConfig::default();
    // The torque limit: 0.25 m/s at 7.57 m/s^2 takes 33 ms.
    let predicted = MAX_WHEEL_SPEED / motors.max_acceleration();
    let measured = time_to_reach(motors, 1.0 - 1e-9);
    assert!(
        (measured - predicted).abs() <= 0.1 * predicted,
        "reached 0.25 m/s after {measured} s, predicted {predicted} s"
    );
    assert!(measured > CONTROL_STEP, "full speed within one control step: {measured} s");
    // The first-order lag: 95 % after 3 time constants.
    let tau = 0.02;
    let lag = time_to_reach(MotorConfig::first_order(tau), 0.95);
    assert!((lag - 3.0 * tau).abs() <= 0.1 * 3.0 * tau, "95 % after {lag} s, predicted {}", 3.0 * tau);
    // Ideal motors: at once.
    assert_eq!(time_to_reach(MotorConfig::ideal(), 1.0), 0.0005);
}

/// Control steps until both wheels turn backwards at nearly full speed,
/// from full speed forwards.
fn reversal_steps(motors: MotorConfig) -> usize {
    let mut w = world(motors, CONTROL_STEP);
    for _ in 0..20 {
        w.step(&[WheelSpeeds::new(1.0, 1.0)]);
    }
    assert!(w.truth().robots[0].wheel_speeds.left > 0.99);
    for k in 1..100 {
        w.step(&[WheelSpeeds::new(-1.0, -1.0)]);
        let speeds = w.truth().robots[0].wheel_speeds;
        if speeds.left <= -0.99 && speeds.right <= -0.99 {
            return k;
        }
    }
    panic!("never reversed");
}

#[test]
fn a_full_reversal_takes_at_least_two_control_steps() {
    assert!(reversal_steps(MotorConfig::default()) >= 2, "default motors reverse in one step");
    assert!(reversal_steps(MotorConfig::first_order(MotorConfig::default().time_constant)) >= 2);
    assert_eq!(reversal_steps(MotorConfig::ideal()), 1);
}

#[test]
fn encoders_count_the_actual_travel() {
    // From rest, the first step covers the ramp: a t^2 / 2 for t < 33 ms.
    let motors = MotorConfig::default();
    let mut w = world(motors, CONTROL_STEP);
    w.step(&[WheelSpeeds::new(1.0, 1.0)]);
    let travel = w.sense(0).wheel_travel;
    let expected = 0.5 * motors.max_acceleration() * CONTROL_STEP * CONTROL_STEP;
    assert!((travel[0] - expected).abs() < 1e-12, "{travel:?} vs {expected}");
    assert!(travel[0] < 0.55 * MAX_WHEEL_SPEED * CONTROL_STEP);
    // And the robot moved by as much.
    let x = w.truth().robots[0].pose.x;
    assert!((x - expected).abs() < 1e-12, "{x}");
    // Alternating full commands: the wheels never get far from where the
    // first command took them; the encoders see it.
    let mut w = world(motors, CONTROL_STEP);
    let mut measured = 0.0f64;
    for k in 0..100 {
        let v = if k % 2 == 0 { 1.0 } else { -1.0 };
        w.step(&[WheelSpeeds::new(v, v)]);
        measured = measured.max(w.sense(0).wheel_travel[0].abs() / (MAX_WHEEL_SPEED * CONTROL_STEP));
    }
    assert!(measured < 0.55, "a vibrating wheel measured {measured} of full speed in a step");
}

#[test]
fn the_robot_path_does_not_depend_on_the_substeps() {
    // A ramp integrated with 2 or with many sub-steps ends at the same pose
    // (the motor model is integrated in closed form; only the arc shape
    // within a sub-step is approximated).
    let motors = MotorConfig::default();
    let mut coarse = world(motors, CONTROL_STEP);
    let mut fine = world(motors, CONTROL_STEP / 8.0);
    for k in 0..40 {
        let c = if (k / 10) % 2 == 0 { WheelSpeeds::new(1.0, 0.3) } else { WheelSpeeds::new(-0.5, 1.0) };
        coarse.step(&[c]);
        for _ in 0..8 {
            fine.step(&[c]);
        }
    }
    let (a, b) = (coarse.truth().robots[0].pose, fine.truth().robots[0].pose);
    assert!((a.x - b.x).hypot(a.y - b.y) < 2e-3, "{a:?} vs {b:?}");
}

#[test]
fn motor_settings_are_read_and_checked() {
    let text = r#"
        environment = "square-1m"
        [motors]
        model = "first-order"
        time-constant = 0.05
    "#;
    let config: arena::session::ArenaConfig = toml::from_str(text).unwrap();
    assert_eq!(config.motors, MotorConfig::first_order(0.05));
    let default: arena::session::ArenaConfig = toml::from_str("environment = \"square-1m\"").unwrap();
    assert_eq!(default.motors, MotorConfig::default());
    let bad: arena::session::ArenaConfig =
        toml::from_str("environment = \"square-1m\"\n[motors]\nmax-torque = 0.0").unwrap();
    let e = bad.world_config(1).unwrap_err().to_string();
    assert!(e.contains("motors.max-torque") && e.contains('0'), "{e}");
    let unknown = toml::from_str::<arena::session::ArenaConfig>("environment = \"square-1m\"\n[motors]\ntorque = 1.0");
    assert!(unknown.unwrap_err().to_string().contains("torque"));
}
