//! The architecture's invariants (ARCHITECTURE.md), checked on the crate
//! graph and the sources: the cores cannot link the network, a runtime or a
//! CLI, and use no I/O of the standard library; only `net` talks to Zenoh,
//! only the codec makes bytes, and the arena and the agents never depend on
//! each other.

use std::fs;
use std::path::{Path, PathBuf};

fn workspace() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().expect("tests/ is in the workspace").to_path_buf()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in fs::read_dir(dir).unwrap_or_else(|e| panic!("cannot read {}: {e}", dir.display())) {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The sans-IO cores: the crates the simulation and the learning are made
/// of. None of them may depend, even indirectly, on the network, an async
/// runtime or a command line parser.
const CORES: [&str; 4] = ["protocol", "fitness", "arena", "agent"];

/// What a core must not link: the compiler then refuses any use of them in
/// a core, wherever the file and whatever its name.
const IO_CRATES: [&str; 4] = ["net", "tokio", "clap", "zenoh"];

/// The packages each workspace member reaches through normal dependencies
/// (not dev or build ones), from `cargo metadata`'s resolved graph.
fn normal_closure() -> std::collections::BTreeMap<String, std::collections::BTreeSet<String>> {
    use std::collections::{BTreeMap, BTreeSet};
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = std::process::Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--locked", "--manifest-path"])
        .arg(workspace().join("Cargo.toml"))
        .output()
        .expect("cannot run cargo metadata");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("cargo metadata prints JSON");
    let names: BTreeMap<&str, &str> = meta["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| (p["id"].as_str().expect("id"), p["name"].as_str().expect("name")))
        .collect();
    let mut edges: BTreeMap<&str, Vec<&str>> = BTreeMap::new();
    for node in meta["resolve"]["nodes"].as_array().expect("resolve nodes") {
        let normal = node["deps"]
            .as_array()
            .expect("deps")
            .iter()
            .filter(|d| d["dep_kinds"].as_array().expect("dep_kinds").iter().any(|k| k["kind"].is_null()));
        edges.insert(node["id"].as_str().expect("id"), normal.map(|d| d["pkg"].as_str().expect("pkg")).collect());
    }
    let mut closure = BTreeMap::new();
    for member in meta["workspace_members"].as_array().expect("workspace members") {
        let root = member.as_str().expect("member id");
        let mut seen = BTreeSet::new();
        let mut todo = vec![root];
        while let Some(id) = todo.pop() {
            for &dep in edges.get(id).map(Vec::as_slice).unwrap_or(&[]) {
                if seen.insert(names[dep].to_string()) {
                    todo.push(dep);
                }
            }
        }
        closure.insert(names[root].to_string(), seen);
    }
    closure
}

#[test]
fn cores_cannot_link_the_network_a_runtime_or_a_cli() {
    let closure = normal_closure();
    // The check sees what it must: the role processes link every one.
    let roles = &closure["roles"];
    for io in IO_CRATES {
        assert!(roles.contains(io), "roles does not reach {io}: is cargo metadata read right?");
    }
    let mut offences = Vec::new();
    for core in CORES {
        let deps = closure.get(core).unwrap_or_else(|| panic!("{core} is not a workspace member"));
        offences.extend(IO_CRATES.iter().filter(|io| deps.contains(**io)).map(|io| format!("{core} depends on {io}")));
    }
    assert!(offences.is_empty(), "sans-IO cores must not link I/O crates:\n{}", offences.join("\n"));
}

/// The in-process run, the studies and the plots need no network, web
/// server or certificates: they build and test without them.
#[test]
fn the_engine_studies_and_plots_link_no_network_web_server_or_certificates() {
    let closure = normal_closure();
    let heavy = ["net", "tokio", "zenoh", "axum", "rcgen"];
    let launch = &closure["launch"];
    for h in heavy {
        assert!(launch.contains(h), "launch does not reach {h}: is cargo metadata read right?");
    }
    let mut offences = Vec::new();
    for krate in ["engine", "study", "plot"] {
        let deps = closure.get(krate).unwrap_or_else(|| panic!("{krate} is not a workspace member"));
        offences.extend(heavy.iter().filter(|h| deps.contains(**h)).map(|h| format!("{krate} depends on {h}")));
    }
    assert!(offences.is_empty(), "{}", offences.join("\n"));
}

/// Source files of the sans-IO cores, but the agent's files (`store.rs`).
fn core_sources() -> Vec<PathBuf> {
    let root = workspace();
    let mut files = Vec::new();
    for krate in CORES {
        rust_files(&root.join(krate).join("src"), &mut files);
    }
    files.retain(|f| !f.ends_with("agent/src/store.rs"));
    assert!(files.len() > 20, "found only {} core files: is the layout what this test expects?", files.len());
    files
}

/// Code lines only: line comments and doc comments are dropped, so that
/// prose may name what the code must not use.
fn code(path: &Path) -> String {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

/// What the standard library offers that a core must not use either (the
/// crates are the compiler's to refuse, above).
#[test]
fn cores_use_no_sockets_threads_clocks_files_or_global_randomness() {
    let forbidden = [
        "std::net",
        "std::thread",
        "Instant::now",
        "SystemTime",
        "thread_rng",
        "rand::rng()",
        "OsRng",
        "from_entropy",
        "std::fs",
        "std::process",
    ];
    let mut offences = Vec::new();
    for file in core_sources() {
        let text = code(&file);
        for word in forbidden {
            if text.contains(word) {
                offences.push(format!("{} uses {word}", file.strip_prefix(workspace()).unwrap_or(&file).display()));
            }
        }
    }
    assert!(
        offences.is_empty(),
        "sans-IO cores must not do I/O, read clocks or use global randomness:\n{}",
        offences.join("\n")
    );
}

#[test]
fn only_the_codec_makes_bytes() {
    let root = workspace();
    let mut files = Vec::new();
    for krate in [
        "protocol",
        "fitness",
        "net",
        "arena",
        "agent",
        "engine",
        "roles",
        "plot",
        "study",
        "view",
        "orchestra",
        "launch",
    ] {
        rust_files(&root.join(krate).join("src"), &mut files);
    }
    let allowed = ["protocol/src/codec.rs", "agent/src/optim/checkpoint.rs"];
    let offences: Vec<String> = files
        .iter()
        .filter(|f| !allowed.iter().any(|a| f.ends_with(a)))
        .filter(|f| code(f).contains("bincode::"))
        .map(|f| f.display().to_string())
        .collect();
    assert!(offences.is_empty(), "bincode outside the codec (and the checkpoint format): {offences:?}");
}

#[test]
fn only_net_talks_to_zenoh() {
    let root = workspace();
    let mut files = Vec::new();
    for krate in
        ["protocol", "fitness", "arena", "agent", "engine", "roles", "plot", "study", "view", "orchestra", "launch"]
    {
        rust_files(&root.join(krate).join("src"), &mut files);
    }
    let offences: Vec<String> =
        files.iter().filter(|f| code(f).contains("zenoh::")).map(|f| f.display().to_string()).collect();
    assert!(offences.is_empty(), "zenoh used outside the net crate: {offences:?}");
}

#[test]
fn arena_and_agent_do_not_depend_on_each_other() {
    let root = workspace();
    for (krate, other) in [("arena", "agent"), ("agent", "arena")] {
        let manifest = fs::read_to_string(root.join(krate).join("Cargo.toml")).expect("manifest");
        let deps = manifest.split("[dev-dependencies]").next().unwrap_or("");
        assert!(
            !deps.lines().any(|l| l.trim_start().starts_with(&format!("{other}."))
                || l.trim_start().starts_with(&format!("{other} "))),
            "{krate} depends on {other}"
        );
        for file in {
            let mut f = Vec::new();
            rust_files(&root.join(krate).join("src"), &mut f);
            f
        } {
            assert!(!code(&file).contains(&format!("{other}::")), "{} uses {other}::", file.display());
        }
    }
}

/// The view stream carries ground truth for people: no agent listens to it
/// (ARCHITECTURE.md, "Ground truth never leaves the arena").
#[test]
fn no_agent_listens_to_the_view_stream() {
    let mut files = Vec::new();
    rust_files(&workspace().join("agent").join("src"), &mut files);
    files.push(workspace().join("roles").join("src").join("agent.rs"));
    assert!(files.len() > 20, "found only {} agent files: is the layout what this test expects?", files.len());
    for file in files {
        let text = code(&file);
        for key in ["view_frame(", "view_layout(", "Message::View", "Message::Layout"] {
            assert!(!text.contains(key), "{} uses {key}: agents must not see ground truth", file.display());
        }
    }
}
