//! ARCHITECTURE.md's "How one step flows" walk keeps its anchors honest:
//! every link ``[`name`](src/file.rs#L123)`` must point at a line that
//! defines `fn name` (the last `::` segment of the name), so that the walk
//! fails here, not in a reader's hands, when code moves.

use std::path::Path;

/// `(name, file, line)` of every ``[`name`](src/…#Ln)`` link in `text`.
fn anchors(text: &str) -> Vec<(String, String, usize)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find("`](src/") {
        let head = &rest[..i];
        let name = head.rfind("[`").map(|j| &head[j + 2..]);
        let tail = &rest[i + 3..];
        let end = tail.find(')').unwrap_or(tail.len());
        let target = &tail[..end];
        if let (Some(name), Some((file, line))) = (name, target.split_once("#L")) {
            let line = line.parse().unwrap_or(0);
            out.push((name.to_string(), file.to_string(), line));
        }
        rest = &tail[end..];
    }
    out
}

#[test]
fn every_step_walk_anchor_names_its_function() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("ARCHITECTURE.md")).unwrap();
    let links = anchors(&text);
    assert!(links.len() >= 15, "only {} anchors found", links.len());
    let mut wrong = Vec::new();
    for (name, file, line) in &links {
        let fname = name.rsplit("::").next().unwrap();
        let want = format!("fn {fname}(");
        let Ok(src) = std::fs::read_to_string(root.join(file)) else {
            wrong.push(format!("{name}: {file} does not exist"));
            continue;
        };
        let lines: Vec<&str> = src.lines().collect();
        let here = line
            .checked_sub(1)
            .and_then(|k| lines.get(k))
            .is_some_and(|l| l.contains(&want) || l.trim_end().ends_with(&format!("fn {fname}")));
        if !here {
            let found: Vec<String> = lines
                .iter()
                .enumerate()
                .filter(|(_, l)| l.contains(&want))
                .map(|(k, _)| format!("#L{}", k + 1))
                .collect();
            wrong.push(format!(
                "{name}: {file}#L{line} does not define fn {fname} (it is at {})",
                if found.is_empty() {
                    "no line of that file".to_string()
                } else {
                    found.join(", ")
                }
            ));
        }
    }
    assert!(
        wrong.is_empty(),
        "ARCHITECTURE.md anchors out of date:\n{}",
        wrong.join("\n")
    );
}

#[test]
fn the_anchor_parser_reads_links() {
    let a = anchors("see [`Simulation::step`](src/sim/simulation.rs#L320) and [`x`](docs/a.md)");
    assert_eq!(
        a,
        vec![(
            "Simulation::step".into(),
            "src/sim/simulation.rs".into(),
            320
        )]
    );
}
