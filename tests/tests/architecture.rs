//! The layout's invariants, checked on the source: no import cycle between the top-level
//! modules of any crate (ARCHITECTURE.md says which way each dependency points), and the
//! recording's field numbers written in one file only.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

// (`cli` has two modules: nothing to check.)
const CRATES: [&str; 6] = [
    "env",
    "datasets",
    "policies",
    "driver",
    "runtime",
    "trainer-bridge",
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The code of a file without comments and without its `#[cfg(test)]` module (tests may
/// reach anywhere; by convention they close the file).
fn code(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let text = text.split("#[cfg(test)]").next().unwrap();
    text.lines()
        .map(|l| l.split("//").next().unwrap())
        .collect::<Vec<_>>()
        .join("\n")
}

/// Top-level module of each file under `src` (`src/a.rs`, `src/a/b.rs` -> `a`; `lib.rs` and
/// binaries are the crate root, which may use anything).
fn module_of(src: &Path, file: &Path) -> Option<String> {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel
        .components()
        .next()?
        .as_os_str()
        .to_string_lossy()
        .to_string();
    let name = first.trim_end_matches(".rs").to_string();
    (name != "lib" && name != "main" && name != "bin").then_some(name)
}

/// Module -> the other top-level modules its code names through `crate::`.
fn graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    let modules: BTreeSet<String> = files.iter().filter_map(|f| module_of(src, f)).collect();
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in &files {
        let Some(m) = module_of(src, f) else { continue };
        let deps = g.entry(m.clone()).or_default();
        let text = code(f);
        for (i, _) in text.match_indices("crate::") {
            let before = text[..i].chars().last();
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue; // `tripod_crate::`, not `crate::`
            }
            let rest = &text[i + "crate::".len()..];
            let rest = rest.trim_start_matches('{').trim_start();
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if name != m && modules.contains(&name) {
                deps.insert(name);
            }
        }
        // `use crate::{a, b::c}` lists name several modules.
        for (i, _) in text.match_indices("crate::{") {
            let list = &text[i + "crate::{".len()..];
            let mut depth = 0;
            let mut item = String::new();
            let mut at_start = true;
            for c in list.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => at_start = true,
                    c if at_start && (c.is_alphanumeric() || c == '_') => item.push(c),
                    _ if !item.is_empty() => {
                        if item != m && modules.contains(&item) {
                            deps.insert(item.clone());
                        }
                        item.clear();
                        at_start = false;
                    }
                    _ => {}
                }
            }
        }
    }
    g
}

/// A cycle of the graph, if any (depth-first search).
fn find_cycle(g: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        n: &str,
        g: &BTreeMap<String, BTreeSet<String>>,
        stack: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = stack.iter().position(|s| s == n) {
            let mut cycle = stack[at..].to_vec();
            cycle.push(n.to_string());
            return Some(cycle);
        }
        if done.contains(n) {
            return None;
        }
        stack.push(n.to_string());
        for d in g.get(n).into_iter().flatten() {
            if let Some(c) = visit(d, g, stack, done) {
                return Some(c);
            }
        }
        stack.pop();
        done.insert(n.to_string());
        None
    }
    let mut done = BTreeSet::new();
    for n in g.keys() {
        if let Some(c) = visit(n, g, &mut Vec::new(), &mut done) {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_import_cycle_between_the_modules_of_any_crate() {
    for krate in CRATES {
        let g = graph(&root().join(krate).join("src"));
        assert!(g.len() > 3, "{krate}: found only {:?}", g.keys());
        if let Some(cycle) = find_cycle(&g) {
            panic!(
                "{krate}: modules import each other in a circle: {}",
                cycle.join(" -> ")
            );
        }
    }
}

#[test]
fn the_cycle_finder_finds_a_cycle() {
    let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (a, b) in [
        ("config", "task"),
        ("task", "physics"),
        ("physics", "config"),
        ("env", "task"),
    ] {
        g.entry(a.into()).or_default().insert(b.into());
    }
    let c = find_cycle(&g).expect("config -> task -> physics -> config");
    assert_eq!(c.first(), c.last());
    assert_eq!(c.len(), 4);
    g.get_mut("physics").unwrap().clear();
    assert_eq!(find_cycle(&g), None);
}

#[test]
fn the_env_layout_points_one_way() {
    // What ARCHITECTURE.md promises: physics knows nothing of the env's config, tasks or
    // sensors; tasks and sensors read physics' state but not the config bundle.
    let g = graph(&root().join("env/src"));
    let deps = |m: &str| g.get(m).cloned().unwrap_or_default();
    // The parser sees the imports that are there.
    for (m, d) in [
        ("env", "physics"),
        ("env", "task"),
        ("config", "physics"),
        ("observation", "sensors"),
        ("observation", "odometry"),
        ("odometry", "sensors"),
    ] {
        assert!(deps(m).contains(d), "{m} should use {d}: {:?}", deps(m));
    }
    for forbidden in [
        "config",
        "task",
        "sensors",
        "env",
        "observation",
        "odometry",
        "randomization",
    ] {
        assert!(
            !deps("physics").contains(forbidden),
            "physics uses {forbidden}"
        );
    }
    for m in ["task", "sensors", "randomization", "odometry"] {
        assert!(!deps(m).contains("config"), "{m} uses config");
    }
    // The estimator sees readings and the robot model only: nothing privileged.
    for privileged in ["physics", "task", "env"] {
        assert!(
            !deps("odometry").contains(privileged),
            "odometry uses {privileged}"
        );
    }
}

#[test]
fn recording_field_numbers_are_written_in_one_file() {
    // `tag = "7"`-style attributes or `= 7;` field declarations name the numbers; only the
    // .proto may.
    let mut files = Vec::new();
    rust_files(&root().join("datasets/src"), &mut files);
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        assert!(
            !text.contains("tag = \""),
            "{} writes protobuf tags",
            f.display()
        );
    }
    let py = std::fs::read_to_string(root().join("trainer-bridge/python/tripod_gym/datasets.py"))
        .unwrap();
    assert!(
        !py.contains("_STEP_BYTES"),
        "datasets.py keeps its own field numbers"
    );
    let proto =
        std::fs::read_to_string(root().join("datasets/proto/tripod_gym/rollout.proto")).unwrap();
    assert!(proto.contains("bytes observations = 10;"));
}
