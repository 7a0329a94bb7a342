//! A checkpoint file as it is read back: header, hash, body, consistency.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    swarm_fuzz::check_checkpoint(bytes);
});
