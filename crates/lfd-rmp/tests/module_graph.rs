//! The crate's modules import each other without a cycle (issue 10: `command`
//! and `status` imported each other for `OperationalMode`, which now lives in
//! `mode`). Reads the sources: `crate::<module>` references outside each
//! file's test module are the edges.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

fn module_graph() -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = BTreeMap::new();
    for entry in std::fs::read_dir(&src).expect("src") {
        let path = entry.expect("entry").path();
        let Some(name) = path.file_stem().and_then(|s| s.to_str()) else {
            continue;
        };
        if path.extension().is_some_and(|e| e == "rs") && name != "lib" {
            let text = std::fs::read_to_string(&path).expect("read");
            // Production code only: the test module may use anything.
            let code = text.split("#[cfg(test)]").next().unwrap_or("").to_string();
            files.insert(name.to_string(), code);
        }
    }
    let names: BTreeSet<String> = files.keys().cloned().collect();
    files
        .iter()
        .map(|(name, code)| {
            let deps = names
                .iter()
                .filter(|other| *other != name && code.contains(&format!("crate::{other}")))
                .cloned()
                .collect();
            (name.clone(), deps)
        })
        .collect()
}

/// A cycle through `at`, if any (depth-first search).
fn find_cycle(
    graph: &BTreeMap<String, BTreeSet<String>>,
    at: &str,
    path: &mut Vec<String>,
    done: &mut BTreeSet<String>,
) -> Option<Vec<String>> {
    if let Some(i) = path.iter().position(|p| p == at) {
        let mut cycle = path[i..].to_vec();
        cycle.push(at.to_string());
        return Some(cycle);
    }
    if done.contains(at) {
        return None;
    }
    path.push(at.to_string());
    for next in graph.get(at).into_iter().flatten() {
        if let Some(c) = find_cycle(graph, next, path, done) {
            return Some(c);
        }
    }
    path.pop();
    done.insert(at.to_string());
    None
}

#[test]
fn modules_import_each_other_without_a_cycle() {
    let graph = module_graph();
    assert!(graph.contains_key("command") && graph.contains_key("status"));
    assert!(graph["command"].contains("mode"), "{graph:?}");
    let mut done = BTreeSet::new();
    for name in graph.keys() {
        if let Some(cycle) = find_cycle(&graph, name, &mut Vec::new(), &mut done) {
            panic!("import cycle: {}", cycle.join(" -> "));
        }
    }
}
