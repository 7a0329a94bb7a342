//! `protocol::decode` on frames that name a `Message::History` (the version
//! header and the variant index are fixed, the body is the fuzzer's), so
//! that the fuzzer spends its time inside this one message's decoder.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|body: &[u8]| {
    swarm_fuzz::check_frame(&swarm_fuzz::framed(10, body));
});
