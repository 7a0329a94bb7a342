//! The one executor of independent jobs over threads, which a study's runs
//! and `swarm bench-fn-table`'s cells share: each worker takes the next
//! job's index until none is left, the owner says stop, or a job failed.

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Runs `work(i)` for every `i` in `0..count` on up to `workers` threads
/// (at least one, at most one per job). A job's `Ok(true)` lets its worker
/// take the next one, `Ok(false)` ends that worker only, and `Err` ends
/// every worker before its next job. No job starts once `go_on()` is
/// false. Returns the first error.
pub fn for_each_index<E: Send>(
    workers: usize,
    count: usize,
    go_on: &(dyn Fn() -> bool + Sync),
    work: &(dyn Fn(usize) -> Result<bool, E> + Sync),
) -> Result<(), E> {
    let next = AtomicUsize::new(0);
    let first_error: Mutex<Option<E>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..workers.max(1).min(count.max(1)) {
            scope.spawn(|| {
                while go_on() && first_error.lock().expect("no panic holds it").is_none() {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    if i >= count {
                        break;
                    }
                    match work(i) {
                        Ok(true) => {}
                        Ok(false) => break,
                        Err(e) => {
                            first_error.lock().expect("no panic holds it").get_or_insert(e);
                            break;
                        }
                    }
                }
            });
        }
    });
    match first_error.into_inner().expect("no panic holds it") {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_job_runs_once_and_the_first_error_stops_the_rest() {
        let ran = Mutex::new(Vec::new());
        for_each_index::<()>(3, 50, &|| true, &|i| {
            ran.lock().unwrap().push(i);
            Ok(true)
        })
        .unwrap();
        let mut ran = ran.into_inner().unwrap();
        ran.sort();
        assert_eq!(ran, (0..50).collect::<Vec<_>>());

        let ran = Mutex::new(Vec::new());
        let out = for_each_index(1, 10, &|| true, &|i| {
            ran.lock().unwrap().push(i);
            if i == 2 { Err(format!("job {i} failed")) } else { Ok(true) }
        });
        assert_eq!(out, Err("job 2 failed".to_string()));
        assert_eq!(ran.into_inner().unwrap(), [0, 1, 2], "no job after the failure");

        let ran = AtomicUsize::new(0);
        for_each_index::<()>(2, 10, &|| false, &|_| {
            ran.fetch_add(1, Ordering::SeqCst);
            Ok(true)
        })
        .unwrap();
        assert_eq!(ran.into_inner(), 0, "nothing starts once told to stop");
    }
}
