//! The repository holds everything its reader needs, and the library's modules depend on each
//! other one way:
//! - no file refers to the design notes outside the repository;
//! - every path that the README and `docs/` cite exists;
//! - zenoh is built without its `tls/` link, and the secure profile's configs use `quic/`;
//! - no two modules of `controller/src` import each other, directly or through others (a
//!   reference to a module with children counts as a reference to each of them; references
//!   between a module and its own ancestors are not counted, that is Rust's module tree).

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Text files of the repository (what git would track: no build output, venvs or runs).
fn text_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if name.starts_with('.')
            || ["target", "out", "node_modules", "__pycache__"].contains(&name.as_str())
            || name.starts_with("target-")
        {
            continue;
        }
        if p.is_dir() {
            text_files(&p, out);
        } else if ["rs", "md", "py", "toml", "sh", "json", "txt", "yaml", "yml", "json5"]
            .iter()
            .any(|x| name.ends_with(&format!(".{x}")))
        {
            out.push(p);
        }
    }
}

#[test]
fn nothing_refers_outside_the_repository() {
    let (notes, shared) = (concat!("DESIGN", ".md"), concat!("../", "shared"));
    let mut files = Vec::new();
    text_files(&repo(), &mut files);
    assert!(files.len() > 100, "only {} files found", files.len());
    let bad: Vec<String> = files
        .iter()
        .filter(|p| std::fs::read_to_string(p).is_ok_and(|t| t.contains(notes) || t.contains(shared)))
        .map(|p| p.strip_prefix(repo()).unwrap().display().to_string())
        .collect();
    assert!(bad.is_empty(), "files that refer to notes outside the repository: {bad:?}");
}

#[test]
fn cited_paths_exist() {
    let root = repo();
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs")).unwrap().map(|e| e.unwrap().path()).collect();
    docs.push(root.join("README.md"));
    let roots = ["controller/", "config/", "docs/", "bridge/", "planner/", "tests/", "scripts/"];
    let mut missing = Vec::new();
    let mut cited = 0;
    for doc in &docs {
        let text = std::fs::read_to_string(doc).unwrap();
        for token in text.split('`').skip(1).step_by(2) {
            let path = token.split_whitespace().next().unwrap_or("").trim_end_matches([',', '.', ':', ')']);
            if !roots.iter().any(|r| path.starts_with(r)) || path.contains('*') || path.contains('<') {
                continue;
            }
            cited += 1;
            if !root.join(path).exists() {
                missing.push(format!("{}: {path}", doc.file_name().unwrap().to_string_lossy()));
            }
        }
    }
    assert!(cited > 50, "only {cited} paths cited");
    assert!(missing.is_empty(), "cited paths that do not exist: {missing:#?}");
}

/// Module path of a source file (`nmpc/cost.rs` -> `nmpc::cost`, `nmpc/mod.rs` -> `nmpc`).
fn module_of(rel: &Path) -> String {
    let s = rel.with_extension("").to_string_lossy().replace('/', "::");
    s.trim_end_matches("::mod").to_string()
}

fn is_ancestor(a: &str, b: &str) -> bool {
    b.starts_with(a) && b[a.len()..].starts_with("::")
}

/// Code without comments (line comments only: the crate uses no block comments) and without its
/// unit tests (whose `super` is the file itself).
fn code(text: &str) -> String {
    let text = text.split("#[cfg(test)]").next().unwrap_or("");
    text.lines().map(|l| l.split("//").next().unwrap_or("")).collect::<Vec<_>>().join("\n")
}

/// Modules named by `crate::a::b` and `super::a` paths in `text` of module `me`.
fn references(me: &str, text: &str, modules: &BTreeSet<String>) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    // `super` is the parent module, whether `me` is a `mod.rs` or a plain file.
    let supers = me.rsplit_once("::").map(|(p, _)| p.to_string()).unwrap_or_default();
    let text = code(text);
    let ident = |c: char| {
        c.is_alphanumeric()
            || c == '_'
            || c == ':'
            || c == '{'
            || c == '}'
            || c == ','
            || c == ' '
            || c == '\n'
            || c == '*'
    };
    for (prefix, base) in [("crate::", String::new()), ("super::", supers.clone())] {
        for (i, _) in text.match_indices(prefix) {
            let rest: String = text[i + prefix.len()..].chars().take_while(|c| ident(*c)).collect();
            // Expand one level of braces: `a::{b, c::d}` -> `a::b`, `a::c::d`.
            let (head, tail) = rest.split_once('{').unwrap_or((&rest, ""));
            let head = head.trim().trim_end_matches("::").to_string();
            let mut paths = vec![head.clone()];
            for part in tail.split('}').next().unwrap_or("").split(',') {
                let part = part.trim();
                if !part.is_empty() {
                    paths.push(format!("{head}::{part}"));
                }
            }
            for p in paths {
                let full = if base.is_empty() { p.clone() } else { format!("{base}::{p}") };
                let segs: Vec<&str> = full.split("::").map(str::trim).filter(|s| !s.is_empty()).collect();
                for k in (1..=segs.len()).rev() {
                    let m = segs[..k].join("::");
                    if modules.contains(&m) {
                        out.insert(m);
                        break;
                    }
                }
            }
        }
    }
    out
}

#[test]
fn modules_depend_one_way() {
    let src = repo().join("controller/src");
    let mut files = Vec::new();
    fn walk(d: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    walk(&src, &mut files);
    let mut modules = BTreeMap::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let m = module_of(rel);
        if m == "lib" || m == "main" || m.starts_with("cli") || m.starts_with("node") {
            continue;
        }
        modules.insert(m, std::fs::read_to_string(f).unwrap());
    }
    let names: BTreeSet<String> = modules.keys().cloned().collect();
    assert!(names.contains("nmpc::cost") && names.contains("wpg::gait"), "{names:?}");
    let mut edges: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (m, text) in &modules {
        let mut to = BTreeSet::new();
        for r in references(m, text, &names) {
            if is_ancestor(&r, m) {
                continue;
            }
            // A module with children stands for each of them.
            for n in names.iter().filter(|n| *n == &r || is_ancestor(&r, n)) {
                if n != m && !is_ancestor(n, m) && !is_ancestor(m, n) {
                    to.insert(n.clone());
                }
            }
        }
        edges.insert(m.clone(), to);
    }
    // Depth-first search for a cycle.
    fn visit(
        m: &str,
        edges: &BTreeMap<String, BTreeSet<String>>,
        state: &mut BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(m.to_string(), 1);
        stack.push(m.to_string());
        for n in &edges[m] {
            match state.get(n).copied().unwrap_or(0) {
                1 => {
                    let i = stack.iter().position(|s| s == n).unwrap();
                    let mut cycle = stack[i..].to_vec();
                    cycle.push(n.clone());
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(n, edges, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m.to_string(), 2);
        None
    }
    let mut state = BTreeMap::new();
    for m in edges.keys() {
        if state.get(m).copied().unwrap_or(0) == 0 {
            let cycle = visit(m, &edges, &mut state, &mut Vec::new());
            assert!(cycle.is_none(), "modules that import each other: {}", cycle.unwrap().join(" -> "));
        }
    }
}

/// The README's two commands (`scripts/demo.sh`, `tests/run_all.sh`) and every script and test
/// share one cargo target directory (`$CARGO_TARGET_DIR`, default `target/`): none picks another,
/// so a fresh machine builds the workspace once.
#[test]
fn one_build_serves_the_demo_and_the_tests() {
    let others = [concat!("target", "-node"), concat!("target", "-sys"), concat!("target", "-bridge")];
    let mut files = Vec::new();
    text_files(&repo(), &mut files);
    let bad: Vec<String> = files
        .iter()
        .filter(|p| std::fs::read_to_string(p).is_ok_and(|t| others.iter().any(|o| t.contains(o))))
        .map(|p| p.strip_prefix(repo()).unwrap().display().to_string())
        .collect();
    assert!(bad.is_empty(), "files that build into another target directory: {bad:?}");
    let demo = std::fs::read_to_string(repo().join("scripts/demo.sh")).unwrap();
    assert!(demo.contains("CARGO_TARGET_DIR:-target}"), "the demo builds where the tests do");
}

#[test]
fn zenoh_is_built_without_its_tls_link() {
    // zenoh's tls/ link reads and writes one rustls connection from two tasks at once (zenoh
    // issue 2557): it aborted the controller in CI. The secure profile runs on quic/ instead
    // (docs/security.md, "Why QUIC").
    let manifest = std::fs::read_to_string(repo().join("Cargo.toml")).unwrap();
    let line = manifest.lines().find(|l| l.starts_with("zenoh =")).expect("the workspace's zenoh dependency");
    assert!(line.contains("default-features = false"), "{line}");
    assert!(line.contains("\"transport_quic\""), "{line}");
    assert!(!line.contains("transport_tls"), "{line}");
    for f in std::fs::read_dir(repo().join("config/zenoh/secure")).unwrap() {
        let path = f.unwrap().path();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(!text.contains("\"tls/"), "{path:?} has a tls/ endpoint");
        assert!(text.contains("\"quic/"), "{path:?} has no quic/ endpoint");
    }
}
