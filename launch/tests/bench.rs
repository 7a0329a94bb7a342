//! `swarm bench --quick` measures the round trip, the distributed loop and
//! the in-process engine end to end, and writes figures that make sense.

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
    let kinds: Vec<&str> = trips.iter().map(|t| t["kind"].as_str().unwrap()).collect();
    assert_eq!(kinds, ["in-process", "cross-process"]);
    for t in trips {
        assert_eq!(t["samples"], 300);
        let (min, p50, p90, p99, max) =
            (number(t, "min_us"), number(t, "p50_us"), number(t, "p90_us"), number(t, "p99_us"), number(t, "max_us"));
        assert!(min > 0.0 && min <= p50 && p50 <= p90 && p90 <= p99 && p99 <= max, "percentiles out of order: {t}");
        assert!(number(t, "ping_bytes") > number(t, "pong_bytes"), "a reading is larger than a command: {t}");
    }

    let loops = report["loops"].as_array().unwrap();
    let mut seen = Vec::new();
    for l in loops {
        let mode = l["mode"].as_str().unwrap();
        let agents = l["agents"].as_u64().unwrap();
        seen.push((mode.to_string(), agents));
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
        }
    }
    seen.sort();
    let expected: Vec<(String, u64)> = [("distributed", 1), ("distributed", 2), ("in-process", 1), ("in-process", 2)]
        .map(|(m, a)| (m.into(), a))
        .into();
    assert_eq!(seen, expected);
    assert!(report["bench_peak_rss_kb"].as_u64().unwrap() > 0);
    let _ = std::fs::remove_dir_all(&dir);
}
