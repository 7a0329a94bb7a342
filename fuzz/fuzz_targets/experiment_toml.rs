//! An experiment file (`swarm run --config`, the roles' `--config`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    swarm_fuzz::check_experiment(bytes);
});
