//! An arena (environment) file.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    swarm_fuzz::check_arena(bytes);
});
