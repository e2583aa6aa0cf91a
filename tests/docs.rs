//! The documentation a clone reads: every relative link of `README.md` and `docs/*.md` leads to
//! a file of the project and, with a `#fragment`, to a heading of that file (GitHub's anchors).

use crate::common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};

/// The text outside fenced code blocks, line by line.
fn prose(text: &str) -> Vec<&str> {
    let mut inside = false;
    text.lines()
        .filter(|l| {
            if l.starts_with("```") {
                inside = !inside;
                return false;
            }
            !inside
        })
        .collect()
}

/// GitHub's anchor of a heading: lower case, letters, digits, `-` and `_` kept, spaces to `-`,
/// everything else dropped; a repeated anchor gets `-1`, `-2`, ….
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for line in prose(text) {
        let Some(title) = line
            .strip_prefix('#')
            .map(|t| t.trim_start_matches('#'))
            .and_then(|t| t.strip_prefix(' '))
        else {
            continue;
        };
        let slug: String = title
            .trim()
            .to_lowercase()
            .chars()
            .filter(|c| c.is_alphanumeric() || matches!(c, ' ' | '-' | '_'))
            .map(|c| if c == ' ' { '-' } else { c })
            .collect();
        let n = seen.entry(slug.clone()).or_insert(0);
        out.insert(if *n == 0 { slug } else { format!("{slug}-{n}") });
        *n += 1;
    }
    out
}

/// The targets of the Markdown links `[text](target)` of a document's prose.
fn links(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in prose(text) {
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            rest = &rest[i + 2..];
            if let Some(end) = rest.find(')') {
                out.push(rest[..end].to_string());
                rest = &rest[end..];
            }
        }
    }
    out
}

/// `path` without `.` and `..` components.
fn normal(path: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in path.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

#[test]
fn every_relative_link_of_the_docs_resolves() {
    let root = common::project_path("");
    let mut bad = Vec::new();
    let mut checked = 0;
    for doc in common::markdown_docs() {
        let text = std::fs::read_to_string(&doc).unwrap();
        let rel = doc.strip_prefix(&root).unwrap().to_path_buf();
        for link in links(&text) {
            if link.contains("://") || link.starts_with("mailto:") {
                continue;
            }
            checked += 1;
            let (file, fragment) = link.split_once('#').unwrap_or((&link, ""));
            let target = if file.is_empty() {
                rel.clone()
            } else {
                normal(&rel.parent().unwrap_or(Path::new("")).join(file))
            };
            let Ok(target_text) = std::fs::read_to_string(root.join(&target)) else {
                if !root.join(&target).is_dir() {
                    bad.push(format!(
                        "{}: `{link}`: no file {}",
                        rel.display(),
                        target.display()
                    ));
                }
                continue;
            };
            if !fragment.is_empty() && !anchors(&target_text).contains(fragment) {
                bad.push(format!(
                    "{}: `{link}`: no heading #{fragment}",
                    rel.display()
                ));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
    assert!(checked > 0, "no links found");
    // the anchor and link rules themselves
    let a = anchors("# Ingest: `[subset]`\n## `[stats]` — model (eq. 3)\n### Ingest: subset\n");
    assert!(
        a.contains("ingest-subset") && a.contains("ingest-subset-1"),
        "{a:?}"
    );
    assert!(a.contains("stats--model-eq-3"), "{a:?}");
    assert!(anchors("```\n# not a heading\n```\n").is_empty());
    assert_eq!(links("see [a](b.md#c) and [d](e)"), ["b.md#c", "e"]);
}
