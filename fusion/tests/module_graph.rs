//! No two modules of the navigation core import each other: the dependencies between sibling
//! modules (any pair where neither contains the other) form no cycle of two. Read from the
//! sources: every `crate::…` and `super::…` path outside comments and test modules, resolved to
//! the file module it names.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Every file module of `src`, by path (`nav::aid::zupt`), with its text.
fn modules(src: &Path) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![src.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            let rel = path.strip_prefix(src).unwrap().with_extension("");
            let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().into_owned()).collect();
            if matches!(parts.last().map(String::as_str), Some("mod" | "lib")) {
                parts.pop();
            }
            out.insert(parts.join("::"), std::fs::read_to_string(&path).unwrap());
        }
    }
    out
}

/// The file modules `module`'s code refers to.
fn dependencies(module: &str, text: &str, known: &BTreeSet<String>) -> BTreeSet<String> {
    let parent = module.rsplit_once("::").map_or("", |(p, _)| p);
    let mut deps = BTreeSet::new();
    for line in text.lines().take_while(|l| !l.trim_start().starts_with("#[cfg(test)]")) {
        let code = line.split("//").next().unwrap_or("");
        for (prefix, base) in [("crate::", String::new()), ("super::", parent.to_string())] {
            for (i, _) in code.match_indices(prefix) {
                let before = code[..i].chars().last();
                if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                    continue;
                }
                let rest: String = code[i + prefix.len()..].chars().take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':').collect();
                let mut path = base.clone();
                let mut target = None;
                for part in rest.split("::").filter(|p| !p.is_empty()) {
                    path = if path.is_empty() { part.to_string() } else { format!("{path}::{part}") };
                    if known.contains(&path) {
                        target = Some(path.clone());
                    }
                }
                let target = target.unwrap_or_else(|| base.clone());
                if target != module {
                    deps.insert(target);
                }
            }
        }
    }
    deps
}

fn contains(outer: &str, inner: &str) -> bool {
    outer.is_empty() || inner == outer || inner.starts_with(&format!("{outer}::"))
}

#[test]
fn no_two_sibling_modules_import_each_other() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let modules = modules(&src);
    let known: BTreeSet<String> = modules.keys().cloned().collect();
    let graph: BTreeMap<&String, BTreeSet<String>> = modules.iter().map(|(m, text)| (m, dependencies(m, text, &known))).collect();
    assert!(graph[&"nav::aid::gnss".to_string()].contains("eskf::control"), "the reader sees imports: {:?}", graph[&"nav::aid::gnss".to_string()]);
    let mut cycles = Vec::new();
    for (a, deps) in &graph {
        for b in deps {
            let mutual = graph.get(b).is_some_and(|d| d.contains(a.as_str()));
            if mutual && a.as_str() < b.as_str() && !contains(a, b) && !contains(b, a) {
                cycles.push(format!("{a} <-> {b}"));
            }
        }
    }
    assert!(cycles.is_empty(), "modules importing each other: {cycles:?}");
}
