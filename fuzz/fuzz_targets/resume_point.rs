//! A resume point as it is read back: header, hash, body, the session in it.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|bytes: &[u8]| {
    swarm_fuzz::check_resume_point(bytes);
});
