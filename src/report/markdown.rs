//! Markdown rendering: the same document, figures as links to the SVG files beside `report.md`.

use super::document::{anchors, Block, Document, RowFlag};
use super::html::status_word;

fn cell(s: &str) -> String {
    s.replace('|', "\\|").replace('\n', " ")
}

/// Render the document as Markdown (GitHub-flavoured tables).
pub(crate) fn render(doc: &Document) -> String {
    let ids = anchors(&doc.blocks);
    let mut m = format!("# {}\n\n", doc.title);
    for b in &doc.blocks {
        match b {
            Block::Heading(l, t) => {
                let l = (*l).clamp(2, 4) as usize;
                m.push_str(&format!("{} {t}\n\n", "#".repeat(l)));
            }
            Block::Para(t) => m.push_str(&format!("{t}\n\n")),
            Block::Note(t) => m.push_str(&format!("> **Note.** {t}\n\n")),
            Block::Banner(t) => m.push_str(&format!("> ⚠ **{t}**\n\n")),
            Block::List(items) => {
                for i in items {
                    m.push_str(&format!("- {i}\n"));
                }
                m.push('\n');
            }
            Block::Links(links) => {
                let parts: Vec<String> = links
                    .iter()
                    .map(|(f, label)| format!("[{label}]({f})"))
                    .collect();
                m.push_str(&format!("{}\n\n", parts.join(" · ")));
            }
            Block::Toc => {
                m.push_str("**Contents**\n\n");
                for (j, x) in doc.blocks.iter().enumerate() {
                    if let Block::Heading(l, t) = x {
                        if *l == 2 || *l == 3 {
                            let indent = if *l == 3 { "  " } else { "" };
                            let id = ids[j].clone().unwrap_or_default();
                            m.push_str(&format!("{indent}- [{}](#{id})\n", t.replace('`', "")));
                        }
                    }
                }
                m.push('\n');
            }
            Block::Verdicts { overall, lines } => {
                m.push_str(&format!("## Verdict: {}\n\n", status_word(*overall)));
                for l in lines {
                    m.push_str(&format!(
                        "- **{}** {}{} — {}\n",
                        status_word(l.status),
                        if l.required { "(required) " } else { "" },
                        l.title,
                        l.detail
                    ));
                }
                m.push('\n');
            }
            Block::Table(t) => {
                if !t.caption.is_empty() {
                    m.push_str(&format!("**{}**\n\n", t.caption));
                }
                m.push_str(&format!(
                    "| {} |\n",
                    t.header
                        .iter()
                        .map(|h| cell(h))
                        .collect::<Vec<_>>()
                        .join(" | ")
                ));
                m.push_str(&format!(
                    "|{}|\n",
                    (0..t.header.len())
                        .map(|i| if t.numeric.get(i).copied().unwrap_or(false) {
                            "---:"
                        } else {
                            "---"
                        })
                        .collect::<Vec<_>>()
                        .join("|")
                ));
                for (ri, r) in t.rows.iter().enumerate() {
                    let outside = t.flag(ri) == RowFlag::Outside;
                    m.push_str(&format!(
                        "| {} |\n",
                        r.iter()
                            .map(|c| {
                                // the outside mark stands out in plain text too
                                if outside && c.starts_with('✗') {
                                    format!("**{}**", cell(c))
                                } else {
                                    cell(c)
                                }
                            })
                            .collect::<Vec<_>>()
                            .join(" | ")
                    ));
                }
                m.push('\n');
            }
            Block::Figure { file, caption } => {
                m.push_str(&format!("![{}]({file})\n\n*{caption}*\n\n", cell(caption)));
            }
        }
    }
    m
}
