//! The maps stay true: every relative link in the repository's Markdown (README.md,
//! ARCHITECTURE.md, docs/ and every other `.md` outside `target/` and hidden directories)
//! names a file or directory inside the repository, and a `#anchor` names a heading of the
//! Markdown file it points at (GitHub's anchors: lower case, punctuation dropped, spaces to
//! hyphens, `-1`, `-2` for repeats). Links to the web (`http:`, `https:`, `mailto:`) are not
//! followed. Code spans and fenced code blocks are not read for links.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeSet;
use std::path::{Component, Path, PathBuf};

/// The repository root (the root package's manifest directory).
fn repo() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every file under `dir` that `keep` takes (by name), in directories that `enter` takes
/// (by name), sorted.
fn walk(
    dir: &Path,
    enter: &dyn Fn(&str) -> bool,
    keep: &dyn Fn(&str) -> bool,
    out: &mut Vec<PathBuf>,
) {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        if path.is_dir() {
            if enter(&name) {
                walk(&path, enter, keep, out);
            }
        } else if keep(&name) {
            out.push(path);
        }
    }
}

/// Every `.md` file under `dir`, skipping hidden directories and build output.
fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let enter = |name: &str| !(name.starts_with('.') || name == "target" || name == "build");
    walk(dir, &enter, &|name| name.ends_with(".md"), out);
}

/// The text of a Markdown file outside fenced code blocks, one entry per line (a line in a
/// fence is left empty, so line numbers still count).
fn prose_lines(text: &str) -> Vec<String> {
    let mut in_fence = false;
    text.lines()
        .map(|line| {
            if line.trim_start().starts_with("```") {
                in_fence = !in_fence;
                return String::new();
            }
            if in_fence {
                String::new()
            } else {
                without_code_spans(line)
            }
        })
        .collect()
}

/// `line` with its `code spans` removed.
fn without_code_spans(line: &str) -> String {
    let mut out = String::new();
    let mut in_code = false;
    for c in line.chars() {
        if c == '`' {
            in_code = !in_code;
        } else if !in_code {
            out.push(c);
        }
    }
    out
}

/// The targets of the inline links (`[text](target)`, images too) and reference
/// definitions (`[label]: target`) on one line.
fn link_targets(line: &str) -> Vec<String> {
    let mut targets = Vec::new();
    let trimmed = line.trim_start();
    if trimmed.starts_with('[')
        && let Some(close) = trimmed.find("]:")
    {
        let rest = trimmed[close + 2..].trim();
        if let Some(target) = rest.split_whitespace().next() {
            targets.push(target.to_string());
        }
        return targets;
    }
    let mut rest = line;
    while let Some(at) = rest.find("](") {
        let after = &rest[at + 2..];
        // A target ends at the parenthesis that closes it (targets may hold balanced ones).
        let mut depth = 0usize;
        let mut end = None;
        for (i, c) in after.char_indices() {
            match c {
                '(' => depth += 1,
                ')' if depth == 0 => {
                    end = Some(i);
                    break;
                }
                ')' => depth -= 1,
                _ => {}
            }
        }
        let Some(end) = end else { break };
        let target = after[..end].split_whitespace().next().unwrap_or("");
        targets.push(target.trim_matches(['<', '>']).to_string());
        rest = &after[end..];
    }
    targets
}

/// GitHub's anchor for a heading's text.
fn slug(heading: &str) -> String {
    heading
        .replace(['`', '*'], "")
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == ' ' || *c == '-' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

/// The anchors of a Markdown file's headings.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen = BTreeSet::new();
    let mut in_fence = false;
    for line in text.lines() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        if in_fence {
            continue;
        }
        let hashes = line.chars().take_while(|c| *c == '#').count();
        if (1..=6).contains(&hashes) && line[hashes..].starts_with(' ') {
            let base = slug(&line[hashes + 1..]);
            let mut anchor = base.clone();
            let mut n = 0;
            while seen.contains(&anchor) {
                n += 1;
                anchor = format!("{base}-{n}");
            }
            seen.insert(anchor);
        }
    }
    seen
}

/// `path` with `.` and `..` resolved lexically; `None` when it climbs above the root.
fn normalise(path: &Path) -> Option<PathBuf> {
    let mut out = PathBuf::new();
    for part in path.components() {
        match part {
            Component::CurDir => {}
            Component::ParentDir => {
                if !out.pop() {
                    return None;
                }
            }
            Component::Normal(p) => out.push(p),
            Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    Some(out)
}

/// What is wrong with one link of `file` (repository-relative), if anything.
fn check(file: &Path, target: &str) -> Option<String> {
    if target.is_empty() {
        return Some("an empty link".into());
    }
    if ["http://", "https://", "mailto:"]
        .iter()
        .any(|s| target.starts_with(s))
    {
        return None;
    }
    let (path_part, anchor) = match target.split_once('#') {
        Some((p, a)) => (p, Some(a)),
        None => (target, None),
    };
    let resolved = if path_part.is_empty() {
        file.to_path_buf()
    } else {
        if path_part.starts_with('/') {
            return Some(format!(
                "`{target}` is an absolute path, not a file of the repository"
            ));
        }
        let joined = file.parent().unwrap().join(path_part);
        match normalise(&joined) {
            Some(p) => p,
            None => return Some(format!("`{target}` points outside the repository")),
        }
    };
    let on_disk = repo().join(&resolved);
    if !on_disk.exists() {
        return Some(format!("`{target}`: no {}", resolved.display()));
    }
    if let Some(anchor) = anchor
        && resolved.extension().is_some_and(|e| e == "md")
    {
        let text = std::fs::read_to_string(&on_disk).unwrap();
        if !anchors(&text).contains(anchor) {
            return Some(format!(
                "`{target}`: {} has no heading with anchor #{anchor}",
                resolved.display()
            ));
        }
    }
    None
}

#[test]
fn every_relative_link_in_the_markdown_resolves() {
    let mut files = Vec::new();
    markdown_files(repo(), &mut files);
    for must in ["README.md", "ARCHITECTURE.md", "docs/README.md"] {
        assert!(
            files.contains(&repo().join(must)),
            "{must} not found among the Markdown files"
        );
    }
    let mut broken = Vec::new();
    let mut links = 0;
    for path in &files {
        let rel = path.strip_prefix(repo()).unwrap();
        let text = std::fs::read_to_string(path).unwrap();
        for (i, line) in prose_lines(&text).iter().enumerate() {
            for target in link_targets(line) {
                links += 1;
                if let Some(why) = check(rel, &target) {
                    broken.push(format!("{}:{}: {why}", rel.display(), i + 1));
                }
            }
        }
    }
    assert!(
        links > 50,
        "only {links} links found: is the parser reading the files?"
    );
    assert!(
        broken.is_empty(),
        "{} broken link(s):\n{}",
        broken.len(),
        broken.join("\n")
    );
}

#[test]
fn the_link_checker_reads_links_and_anchors_as_github_does() {
    assert_eq!(
        link_targets("see [a](docs/a.md#x-y) and ![b](b.png \"t\"), [c](f(1).md)"),
        ["docs/a.md#x-y", "b.png", "f(1).md"]
    );
    assert_eq!(link_targets("[ref]: ../x.md"), ["../x.md"]);
    assert!(link_targets(&without_code_spans("`[not](a link)`")).is_empty());
    assert_eq!(slug("Sessions and subjects"), "sessions-and-subjects");
    assert_eq!(
        slug("Recordings: manifests, marker sets, calibration"),
        "recordings-manifests-marker-sets-calibration"
    );
    assert_eq!(slug("`point_contact_external`"), "point_contact_external");
    let a = anchors("# A\n## A\n```\n# not a heading\n```\n#nope\n");
    assert_eq!(a, BTreeSet::from(["a".to_string(), "a-1".to_string()]));
    assert!(check(Path::new("docs/x.md"), "../../elsewhere.md").is_some());
    assert!(check(Path::new("README.md"), "/etc/passwd").is_some());
    assert!(check(Path::new("README.md"), "https://example.invalid").is_none());
}

/// Every `.rs` file under `src` that is a module of the library, as its path relative to
/// `src`: unit tests in a `tests.rs` of their own and binaries under `bin/` (a binary's files
/// are its crate's own map, genud's under `genud/`) are left out.
fn rust_modules(src: &Path) -> Vec<PathBuf> {
    let mut files = Vec::new();
    let keep = |name: &str| name.ends_with(".rs") && name != "tests.rs";
    walk(src, &|name| name != "bin", &keep, &mut files);
    files
        .into_iter()
        .map(|f| f.strip_prefix(src).unwrap().to_path_buf())
        .collect()
}

/// The ways ARCHITECTURE.md may name the module in `file` (relative to its crate's `src/`):
/// its path (`offline/report/drawing.rs`; a `mod.rs` by its folder, `formats/trial/`), its
/// module path (`offline::report::drawing`), or, for a module at the crate's top, its name in
/// a code span (`` `config` ``).
fn names_for(file: &Path) -> Vec<String> {
    let path = file.to_string_lossy().replace('\\', "/");
    let module = path
        .strip_suffix("/mod.rs")
        .unwrap_or(path.strip_suffix(".rs").unwrap());
    let mut names = vec![path.clone(), module.replace('/', "::")];
    if path.ends_with("/mod.rs") {
        names.push(format!("{module}/"));
    }
    if !module.contains('/') {
        names.push(format!("`{module}`"));
    }
    names
}

#[test]
fn every_module_of_the_client_and_the_daemon_is_on_the_map() {
    let map = std::fs::read_to_string(repo().join("ARCHITECTURE.md")).unwrap();
    let mut missing = Vec::new();
    for krate in ["client", "daemon", "genud"] {
        let src = repo().join(krate).join("src");
        if krate == "genud" && !src.is_dir() {
            continue;
        }
        for file in rust_modules(&src) {
            if !names_for(&file).iter().any(|n| map.contains(n.as_str())) {
                missing.push(format!("{krate}/src/{}", file.display()));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "modules ARCHITECTURE.md does not name (by path, module path, or a top-level \
         module's name in a code span); add each to its crate's code map:\n  {}",
        missing.join("\n  ")
    );
}

#[test]
fn a_module_is_named_by_its_path_its_module_path_or_its_top_level_name() {
    assert_eq!(
        names_for(Path::new("offline/report/drawing.rs")),
        ["offline/report/drawing.rs", "offline::report::drawing"]
    );
    assert_eq!(
        names_for(Path::new("formats/trial/mod.rs")),
        ["formats/trial/mod.rs", "formats::trial", "formats/trial/"]
    );
    assert_eq!(
        names_for(Path::new("config.rs")),
        ["config.rs", "config", "`config`"]
    );
}
