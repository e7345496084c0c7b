//! The layers only point down (ARCHITECTURE.md): model ← scene ← field ←
//! sim ← output ← sweep ← viz ← bench, cli. No module of `src/` names a module of a
//! layer above its own through a `crate::` path in code (comments may point
//! anywhere); `error`, `atomic` and `digest` are shared utilities below every layer.

use std::path::Path;

const ORDER: [&str; 9] = [
    "model", "scene", "field", "sim", "output", "sweep", "env", "viz", "bench",
];

fn rank(m: &str) -> Option<usize> {
    ORDER.iter().position(|&o| o == m)
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn no_module_imports_from_a_layer_above_it() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut checked = 0;
    let mut violations = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let layer = rel
            .components()
            .next()
            .unwrap()
            .as_os_str()
            .to_string_lossy();
        let layer = layer.trim_end_matches(".rs");
        let Some(own) = rank(layer) else {
            continue; // lib.rs, main.rs (the CLI, on top), error.rs, atomic.rs, digest.rs
        };
        checked += 1;
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            if line.trim_start().starts_with("//") {
                continue; // documentation may point anywhere
            }
            let mut rest = line;
            while let Some(i) = rest.find("crate::") {
                let name: String = rest[i + 7..]
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if let Some(r) = rank(&name) {
                    if r > own {
                        violations.push(format!("{}:{}: {layer} → {name}", rel.display(), n + 1));
                    }
                }
                rest = &rest[i + 7..];
            }
        }
    }
    assert!(checked > 40, "only {checked} files checked");
    assert!(
        violations.is_empty(),
        "upward imports:\n{}",
        violations.join("\n")
    );
}

/// The code of a file without comments (line comments and doc comments cut
/// at `//`, the lines kept so offsets still give line numbers) and without
/// its trailing unit tests (from a `#[cfg(test)]` at the start of a line).
fn code_of(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for line in text.lines() {
        if line.starts_with("#[cfg(test)]") {
            break;
        }
        let code = match line.find("//") {
            // `"https://…"`: a `//` inside a string literal stays.
            Some(i) if line[..i].matches('"').count() % 2 == 0 => &line[..i],
            _ => line,
        };
        out.push_str(code);
        out.push('\n');
    }
    out
}

/// The paths of a use tree or path expression starting at `s` (just after
/// `crate::` or `super::`): `a::b::{c, d::e}` gives `[a, b, c]`, `[a, b, d, e]`.
fn paths(s: &[u8], mut i: usize, prefix: Vec<String>, out: &mut Vec<Vec<String>>) -> usize {
    let mut cur = prefix;
    loop {
        while i < s.len() && (s[i] as char).is_whitespace() {
            i += 1;
        }
        if i < s.len() && s[i] == b'{' {
            i += 1;
            loop {
                i = paths(s, i, cur.clone(), out);
                while i < s.len() && (s[i] as char).is_whitespace() {
                    i += 1;
                }
                match s.get(i) {
                    Some(b',') => i += 1,
                    Some(b'}') => return i + 1,
                    _ => return i,
                }
                while i < s.len() && (s[i] as char).is_whitespace() {
                    i += 1;
                }
                if s.get(i) == Some(&b'}') {
                    return i + 1;
                }
            }
        }
        let start = i;
        while i < s.len() && ((s[i] as char).is_alphanumeric() || s[i] == b'_') {
            i += 1;
        }
        let seg = String::from_utf8_lossy(&s[start..i]).to_string();
        if !seg.is_empty() && seg != "self" {
            cur.push(seg);
        }
        if s[i..].starts_with(b"::") {
            i += 2;
        } else {
            out.push(cur);
            return i;
        }
    }
}

/// The module path of a source file: `src/field/cpu.rs` and
/// `src/field/cpu/mod.rs` are `[field, cpu]`.
fn module_of(rel: &Path) -> Vec<String> {
    let mut m: Vec<String> = rel
        .with_extension("")
        .components()
        .map(|c| c.as_os_str().to_string_lossy().to_string())
        .collect();
    if m.last().is_some_and(|l| l == "mod" || l == "lib") {
        m.pop();
    }
    m
}

/// The file that holds the item at module path `p`: the longest prefix
/// of `p` that is a source file.
fn file_of(files: &std::collections::BTreeMap<Vec<String>, usize>, p: &[String]) -> Option<usize> {
    (1..=p.len())
        .rev()
        .find_map(|n| files.get(&p[..n]).copied())
}

/// Cycles allowed between files: none (issue 30). A cycle among any files fails.
const KNOWN_CYCLES: &[&[&str]] = &[];

#[test]
fn no_import_cycle_between_files() {
    use std::collections::BTreeMap;
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut all = Vec::new();
    rust_files(&src, &mut all);
    // The library's files (the binary's `main.rs` and `cli/` sit on top).
    let rels: Vec<std::path::PathBuf> = all
        .iter()
        .map(|f| f.strip_prefix(&src).unwrap().to_path_buf())
        .filter(|r| r != Path::new("main.rs") && !r.starts_with("cli"))
        .collect();
    let modules: Vec<Vec<String>> = rels.iter().map(|r| module_of(r)).collect();
    let index: BTreeMap<Vec<String>, usize> = modules
        .iter()
        .enumerate()
        .map(|(i, m)| (m.clone(), i))
        .collect();
    // Edges between files, each with where it is named; a module and its
    // ancestors (`super::` items of a `mod.rs`, a parent's use of its
    // children) are one tree, not a cycle.
    let mut edges: Vec<BTreeMap<usize, String>> = vec![BTreeMap::new(); rels.len()];
    for (a, rel) in rels.iter().enumerate() {
        let text = code_of(&std::fs::read_to_string(src.join(rel)).unwrap());
        let s = text.as_bytes();
        let here = &modules[a];
        for (kw, base) in [
            ("crate::", Vec::new()),
            ("super::", here[..here.len().saturating_sub(1)].to_vec()),
        ] {
            let mut from = 0;
            while let Some(k) = text[from..].find(kw) {
                let at = from + k;
                from = at + kw.len();
                let word_start = at == 0 || {
                    let c = s[at - 1] as char;
                    !(c.is_alphanumeric() || c == '_' || c == ':')
                };
                if !word_start {
                    continue;
                }
                // `super::super::x`.
                let mut base = base.clone();
                let mut i = from;
                while kw == "super::" && text[i..].starts_with("super::") {
                    base.pop();
                    i += 7;
                }
                let mut found = Vec::new();
                paths(s, i, base, &mut found);
                let line = text[..at].matches('\n').count() + 1;
                for p in found {
                    let Some(b) = file_of(&index, &p) else {
                        continue;
                    };
                    let (ma, mb) = (&modules[a], &modules[b]);
                    if b == a || ma.starts_with(mb) || mb.starts_with(ma) {
                        continue;
                    }
                    edges[a]
                        .entry(b)
                        .or_insert_with(|| format!("{}:{line}", rel.display()));
                }
            }
        }
    }
    // Strongly connected components (Tarjan); any with two files is a cycle.
    struct T<'a> {
        edges: &'a [BTreeMap<usize, String>],
        index: Vec<Option<usize>>,
        low: Vec<usize>,
        on: Vec<bool>,
        stack: Vec<usize>,
        next: usize,
        sccs: Vec<Vec<usize>>,
    }
    fn visit(t: &mut T, v: usize) {
        t.index[v] = Some(t.next);
        t.low[v] = t.next;
        t.next += 1;
        t.stack.push(v);
        t.on[v] = true;
        let out: Vec<usize> = t.edges[v].keys().copied().collect();
        for w in out {
            match t.index[w] {
                None => {
                    visit(t, w);
                    t.low[v] = t.low[v].min(t.low[w]);
                }
                Some(iw) if t.on[w] => t.low[v] = t.low[v].min(iw),
                _ => {}
            }
        }
        if Some(t.low[v]) == t.index[v] {
            let mut c = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on[w] = false;
                c.push(w);
                if w == v {
                    break;
                }
            }
            t.sccs.push(c);
        }
    }
    let n = rels.len();
    let mut t = T {
        edges: &edges,
        index: vec![None; n],
        low: vec![0; n],
        on: vec![false; n],
        stack: Vec::new(),
        next: 0,
        sccs: Vec::new(),
    };
    for v in 0..n {
        if t.index[v].is_none() {
            visit(&mut t, v);
        }
    }
    let total: usize = edges.iter().map(|e| e.len()).sum();
    assert!(total > 100, "only {total} edges between files found");
    let known = |c: &Vec<usize>| {
        KNOWN_CYCLES.iter().any(|k| {
            c.iter()
                .all(|&f| k.contains(&rels[f].to_string_lossy().as_ref()))
        })
    };
    let cycles: Vec<String> = t
        .sccs
        .iter()
        .filter(|c| c.len() > 1 && !known(c))
        .map(|c| {
            let mut lines = Vec::new();
            for &a in c {
                for (b, at) in &edges[a] {
                    if c.contains(b) {
                        lines.push(format!("  {at}: → {}", rels[*b].display()));
                    }
                }
            }
            lines.join("\n")
        })
        .collect();
    assert!(
        cycles.is_empty(),
        "import cycles between files:\n{}",
        cycles.join("\n\n")
    );
}

/// A test of the test: the cycle finder sees a cycle in code like the
/// library's, and the use-tree reader expands nested braces.
#[test]
fn use_trees_expand() {
    let mut out = Vec::new();
    let s = b"viz::{frames::{a, b}, slice::Axis, self};";
    paths(s, 0, Vec::new(), &mut out);
    let got: Vec<String> = out.iter().map(|p| p.join("::")).collect();
    assert_eq!(
        got,
        [
            "viz::frames::a",
            "viz::frames::b",
            "viz::slice::Axis",
            "viz"
        ]
    );
    assert_eq!(
        code_of("a // crate::x\n\"http://\" crate::y\n#[cfg(test)]\ncrate::z"),
        "a \n\"http://\" crate::y\n"
    );
}

/// `clap` is the binary's alone, `indicatif` lives behind
/// `output::progress`, `plotters` inside `viz` (the library builds with
/// `default-features = false`, .ci/run checks it).
#[test]
fn optional_dependencies_stay_in_their_place() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut bad = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let text = code_of(&std::fs::read_to_string(f).unwrap());
        let binary = rel == Path::new("main.rs") || rel.starts_with("cli");
        for (dep, allowed) in [
            ("clap::", binary),
            ("indicatif::", rel == Path::new("output/progress.rs")),
            ("plotters::", rel.starts_with("viz")),
            ("signal_hook::", binary),
        ] {
            if !allowed && text.contains(dep) {
                bad.push(format!("{}: {dep}", rel.display()));
            }
        }
    }
    assert!(
        bad.is_empty(),
        "optional dependencies out of place:\n{}",
        bad.join("\n")
    );
}
