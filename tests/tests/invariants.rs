//! The architecture's invariants (ARCHITECTURE.md), checked on the sources:
//! the cores are sans-IO, only `net` talks to Zenoh, only the codec makes
//! bytes, and the arena and the agents never depend on each other.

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

/// Source files of the sans-IO cores: every library module of protocol,
/// fitness, arena and agent except the process shells and the agent's files.
fn core_sources() -> Vec<PathBuf> {
    let root = workspace();
    let mut files = Vec::new();
    for krate in ["protocol", "fitness", "arena", "agent"] {
        rust_files(&root.join(krate).join("src"), &mut files);
    }
    files.retain(|f| {
        let name = f.file_name().and_then(|n| n.to_str()).unwrap_or("");
        // node.rs: the process shells; store.rs: the agent's files.
        name != "node.rs" && name != "main.rs" && name != "store.rs"
    });
    assert!(files.len() > 20, "found only {} core files: is the layout what this test expects?", files.len());
    files
}

/// Code lines only: line comments and doc comments are dropped, so that
/// prose may name what the code must not use.
fn code(path: &Path) -> String {
    let text = fs::read_to_string(path).unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    text.lines().filter(|l| !l.trim_start().starts_with("//")).collect::<Vec<_>>().join("\n")
}

#[test]
fn cores_are_sans_io() {
    let forbidden = [
        "tokio",
        "zenoh",
        "net::",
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
    for krate in ["protocol", "fitness", "net", "arena", "agent", "launch"] {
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
    for krate in ["protocol", "fitness", "arena", "agent", "launch"] {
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
    assert!(!files.is_empty());
    for file in files {
        let text = code(&file);
        for key in ["view_frame(", "view_layout(", "Message::View", "Message::Layout"] {
            assert!(!text.contains(key), "{} uses {key}: agents must not see ground truth", file.display());
        }
    }
}
