//! `protocol::decode` on any bytes: every frame a stranger could put on a key.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|frame: &[u8]| {
    swarm_fuzz::check_frame(frame);
});
