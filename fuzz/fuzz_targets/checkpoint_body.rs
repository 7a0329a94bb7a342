//! A checkpoint body behind a correct header, so that the fuzzer's bytes
//! reach the body's decoder and the consistency checks (random bytes never
//! pass the hash).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|body: &[u8]| {
    swarm_fuzz::check_checkpoint(&swarm_fuzz::with_header(body));
});
