//! `swarm bench --quick` measures the raw floors, the Zenoh round trip over
//! every link, the distributed loop under each and the in-process engine
//! end to end, and writes figures that make sense.

use std::process::Command;

use serde_json::Value;

fn number(v: &Value, field: &str) -> f64 {
    v[field].as_f64().unwrap_or_else(|| panic!("{field} is not a number in {v}"))
}

#[test]
fn quick_bench_writes_sane_json() {
    let dir = std::env::temp_dir().join(format!("swarm-bench-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let json = dir.join("bench.json");
    let out = Command::new(env!("CARGO_BIN_EXE_swarm"))
        .args(["bench", "--quick", "--keep"])
        .arg(dir.join("runs"))
        .arg("--json")
        .arg(&json)
        .output()
        .expect("swarm runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "swarm bench failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("| learning loop |"), "no Markdown table on stdout:\n{stdout}");

    let report: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let trips = report["round_trips"].as_array().unwrap();
    let rows: Vec<(String, String, String)> = trips
        .iter()
        .map(|t| {
            let name = |f: &str| t[f].as_str().unwrap_or("-").to_string();
            (name("kind"), name("transport"), name("load"))
        })
        .collect();
    let links = ["tcp", "tcp-low-latency", "unix", "unix-low-latency"];
    let mut expected = Vec::new();
    for load in ["idle", "other-core-busy"] {
        expected.push(("raw tcp".to_string(), "-".to_string(), load.to_string()));
        expected.push(("raw unix".into(), "-".into(), load.into()));
        expected.push(("zenoh in-process".into(), "tcp".into(), load.into()));
        for link in links {
            expected.push(("zenoh".into(), link.into(), load.into()));
        }
    }
    assert_eq!(rows, expected);
    for t in trips {
        assert_eq!(t["samples"], 300);
        let (min, p50, p90, p99, max) =
            (number(t, "min_us"), number(t, "p50_us"), number(t, "p90_us"), number(t, "p99_us"), number(t, "max_us"));
        assert!(min > 0.0 && min <= p50 && p50 <= p90 && p90 <= p99 && p99 <= max, "percentiles out of order: {t}");
        assert!(number(t, "cpu_us") > 0.0 && number(t, "context_switches") > 0.0, "no usage counted: {t}");
        assert!(number(t, "over_floor") > 0.0, "{t}");
        if t["kind"] != "raw tcp" && t["kind"] != "raw unix" {
            assert!(number(t, "ping_bytes") > number(t, "pong_bytes"), "a reading is larger than a command: {t}");
        }
    }
    // Each raw tcp row is its load's floor.
    for t in trips.iter().filter(|t| t["kind"] == "raw tcp") {
        assert_eq!(number(t, "over_floor"), 1.0, "{t}");
    }

    let loops = report["loops"].as_array().unwrap();
    let mut seen = Vec::new();
    for l in loops {
        let mode = l["mode"].as_str().unwrap();
        let agents = l["agents"].as_u64().unwrap();
        seen.push((mode.to_string(), l["transport"].as_str().unwrap_or("-").to_string(), agents));
        for field in ["cpu_us_per_step", "cpu_us_per_agent_step"] {
            assert!(number(l, field) > 0.0, "{field} of {mode} with {agents} agents is not positive: {l}");
        }
        // A distributed step wakes processes; in process, nothing need block.
        let switches = number(l, "context_switches_per_step");
        assert!(if mode == "distributed" { switches > 0.0 } else { switches >= 0.0 }, "{l}");
        assert!(l["rounds"].as_u64().unwrap() > 0, "{l}");
        for field in ["learning_seconds", "per_step_us", "per_step_over_rtt", "real_time_factor"] {
            assert!(number(l, field) > 0.0, "{field} of {mode} with {agents} agents is not positive: {l}");
        }
        let rounds = l["rounds"].as_f64().unwrap();
        let steps = l["steps_per_round"].as_f64().unwrap();
        let per_step = number(l, "learning_seconds") * 1e6 / (rounds * steps);
        assert!(
            (per_step - number(l, "per_step_us")).abs() <= 1e-6 * per_step,
            "per step is not learning / steps: {l}"
        );
        if mode == "distributed" {
            assert_eq!(l["same_history_as_in_process"], true, "distributed and in-process histories differ: {l}");
            let memory = l["peak_rss_kb"].as_object().unwrap();
            assert_eq!(memory.len() as u64, agents + 1, "one arena and {agents} agents: {l}");
            assert!(memory.values().all(|v| v.as_u64().unwrap() > 0), "{l}");
            let share = number(l, "stepping_share");
            assert!(share > 0.0 && share <= 1.0, "{l}");
            assert!(number(l, "per_step_over_floor") > 0.0, "{l}");
        }
    }
    seen.sort();
    let mut expected: Vec<(String, String, u64)> = Vec::new();
    for agents in [1, 2] {
        expected.push(("in-process".into(), "-".into(), agents));
        for link in links {
            expected.push(("distributed".into(), link.into(), agents));
        }
    }
    expected.sort();
    assert_eq!(seen, expected);
    assert!(report["bench_peak_rss_kb"].as_u64().unwrap() > 0);
    let _ = std::fs::remove_dir_all(&dir);
}
