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
