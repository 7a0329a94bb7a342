//! The reject counter the shells share between Zenoh's receive threads
//! (kept out of the crate's sources, which must not use threads: the
//! sans-IO invariant of `tests/tests/invariants.rs`).

use std::time::Duration;

use protocol::RejectCounter;
use protocol::codec::RejectReason;

#[test]
fn the_counter_is_shared_by_threads() {
    let counter = std::sync::Arc::new(RejectCounter::new());
    let handles: Vec<_> = (0..4)
        .map(|_| {
            let c = counter.clone();
            std::thread::spawn(move || {
                for _ in 0..1000 {
                    c.decode("k", &[], Duration::ZERO);
                }
            })
        })
        .collect();
    for h in handles {
        h.join().unwrap();
    }
    assert_eq!(counter.counts().of(RejectReason::TooShort), 4000);
    assert_eq!(counter.flush(Duration::from_secs(1)).total, 4000);
}
