//! HTML rendering: one self-contained file (inline CSS, SVG figures inlined), no scripts, no
//! external resources, so it opens offline. Inline `code` and **bold** of the document's text
//! become `<code>` and `<strong>`; rows outside their interval are marked in colour and text.

use super::document::{anchors, Block, Document, RowFlag, Table, VerdictLine};
use super::verdict::Status;

pub(crate) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            _ => out.push(c),
        }
    }
    out
}

/// Escape `s` and render its inline markup: `code` spans and **bold** (the Markdown the
/// document's text uses, so both renderings read alike).
pub(crate) fn inline(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 16);
    let mut rest = s;
    while !rest.is_empty() {
        let tick = rest.find('`');
        let bold = rest.find("**");
        match (tick, bold) {
            (Some(t), b) if b.is_none_or(|b| t < b) => {
                if let Some(end) = rest[t + 1..].find('`') {
                    out.push_str(&escape(&rest[..t]));
                    out.push_str("<code>");
                    out.push_str(&escape(&rest[t + 1..t + 1 + end]));
                    out.push_str("</code>");
                    rest = &rest[t + 2 + end..];
                } else {
                    out.push_str(&escape(rest));
                    rest = "";
                }
            }
            (_, Some(b)) => {
                if let Some(end) = rest[b + 2..].find("**") {
                    out.push_str(&escape(&rest[..b]));
                    out.push_str("<strong>");
                    out.push_str(&inline(&rest[b + 2..b + 2 + end]));
                    out.push_str("</strong>");
                    rest = &rest[b + 4 + end..];
                } else {
                    out.push_str(&escape(rest));
                    rest = "";
                }
            }
            _ => {
                out.push_str(&escape(rest));
                rest = "";
            }
        }
    }
    out
}

const STYLE: &str = "body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}\
table{border-collapse:collapse;margin:.6em 0 1.4em;font-size:.9em}\
th,td{border:1px solid #ccc;padding:.25em .6em}th{background:#f2f2f2}td.n{text-align:right;font-variant-numeric:tabular-nums}\
tr.out td{background:#fde8e8}tr.out td.flag{color:#a40000;font-weight:600}tr.in td.flag{color:#1a7f37}\
caption{caption-side:top;text-align:left;font-weight:600;padding:.3em 0}\
code{background:#f3f3f3;padding:0 .25em;border-radius:3px;font-size:.92em}\
.note{background:#fff7e0;border-left:4px solid #e0a800;padding:.4em .8em;margin:.8em 0}\
.banner{background:#fde8e8;border:2px solid #c00;color:#700;padding:.6em 1em;margin:1em 0;font-weight:600}\
.verdicts{border:2px solid #888;padding:.6em 1em;margin:1em 0}.verdicts.pass{border-color:#1a7f37}.verdicts.fail{border-color:#c00}\
.verdicts h2{margin-top:.2em;border:0}.verdicts ul{list-style:none;padding-left:0}\
.v{display:inline-block;min-width:7.5em;font-weight:700;padding:0 .4em;margin-right:.5em;border-radius:3px;color:#fff;text-align:center}\
.v.pass{background:#1a7f37}.v.fail{background:#c00}.v.unavailable{background:#8a6d00}\
nav.toc{background:#f7f7f7;padding:.4em 1em;margin:1em 0}nav.toc ol{margin:.2em 0}\
figure{margin:1em 0}figcaption{font-size:.9em;color:#444}h1{border-bottom:2px solid #333}h2{border-bottom:1px solid #bbb;margin-top:2em}";

fn status_class(s: Status) -> &'static str {
    s.as_str()
}

/// The verdict's word as the panel shows it.
pub(crate) fn status_word(s: Status) -> &'static str {
    match s {
        Status::Pass => "PASS",
        Status::Fail => "FAIL",
        Status::Unavailable => "NOT JUDGED",
    }
}

/// Render the document as a standalone HTML page.
pub(crate) fn render(doc: &Document) -> String {
    let ids = anchors(&doc.blocks);
    let mut h = String::new();
    h.push_str("<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n");
    h.push_str(&format!("<title>{}</title>\n", escape(&doc.title)));
    h.push_str(&format!("<style>{STYLE}</style>\n</head>\n<body>\n"));
    h.push_str(&format!("<h1>{}</h1>\n", inline(&doc.title)));
    for (bi, b) in doc.blocks.iter().enumerate() {
        match b {
            Block::Heading(l, t) => {
                let l = (*l).clamp(2, 4);
                let id = ids[bi].clone().unwrap_or_default();
                h.push_str(&format!(
                    "<h{l} id=\"{}\">{}</h{l}>\n",
                    escape(&id),
                    inline(t)
                ));
            }
            Block::Para(t) => h.push_str(&format!("<p>{}</p>\n", inline(t))),
            Block::Note(t) => h.push_str(&format!("<p class=\"note\">{}</p>\n", inline(t))),
            Block::Banner(t) => h.push_str(&format!("<p class=\"banner\">{}</p>\n", inline(t))),
            Block::List(items) => {
                h.push_str("<ul>\n");
                for i in items {
                    h.push_str(&format!("<li>{}</li>\n", inline(i)));
                }
                h.push_str("</ul>\n");
            }
            Block::Links(links) => {
                let parts: Vec<String> = links
                    .iter()
                    .map(|(f, label)| format!("<a href=\"{}\">{}</a>", escape(f), inline(label)))
                    .collect();
                h.push_str(&format!("<p>{}</p>\n", parts.join(" · ")));
            }
            Block::Toc => toc(&mut h, doc, &ids),
            Block::Verdicts { overall, lines } => verdicts(&mut h, *overall, lines),
            Block::Table(t) => table(&mut h, t),
            Block::Figure { file, caption } => {
                h.push_str("<figure>\n");
                match doc.svg(file) {
                    Some(svg) => h.push_str(strip_prolog(svg)),
                    None => h.push_str(&format!(
                        "<p class=\"note\">figure {} is missing</p>",
                        escape(file)
                    )),
                }
                h.push_str(&format!(
                    "\n<figcaption>{}</figcaption>\n</figure>\n",
                    inline(caption)
                ));
            }
        }
    }
    h.push_str("</body>\n</html>\n");
    h
}

/// The contents: every level-2 heading, with its level-3 headings nested.
fn toc(h: &mut String, doc: &Document, ids: &[Option<String>]) {
    h.push_str("<nav class=\"toc\"><strong>Contents</strong>\n<ol>\n");
    let mut open_sub = false;
    for (j, x) in doc.blocks.iter().enumerate() {
        let Block::Heading(l, t) = x else { continue };
        let id = ids[j].clone().unwrap_or_default();
        let link = format!("<a href=\"#{}\">{}</a>", escape(&id), inline(t));
        match l {
            2 => {
                if open_sub {
                    h.push_str("</ol></li>\n");
                    open_sub = false;
                }
                // closed when the next level-2 heading (or the end) comes
                h.push_str(&format!("<li>{link}"));
                let next_is_sub = doc.blocks[j + 1..]
                    .iter()
                    .find_map(|y| match y {
                        Block::Heading(l, _) => Some(*l == 3),
                        _ => None,
                    })
                    .unwrap_or(false);
                if next_is_sub {
                    h.push_str("<ol>\n");
                    open_sub = true;
                } else {
                    h.push_str("</li>\n");
                }
            }
            3 if open_sub => h.push_str(&format!("<li>{link}</li>\n")),
            _ => {}
        }
    }
    if open_sub {
        h.push_str("</ol></li>\n");
    }
    h.push_str("</ol></nav>\n");
}

/// The verdict panel: the overall verdict and one line per criterion.
fn verdicts(h: &mut String, overall: Status, lines: &[VerdictLine]) {
    let id = "verdicts";
    h.push_str(&format!(
        "<section class=\"verdicts {}\" id=\"{id}\">\n<h2>Verdict: <span class=\"v {}\">{}</span></h2>\n<ul>\n",
        status_class(overall),
        status_class(overall),
        status_word(overall)
    ));
    for l in lines {
        h.push_str(&format!(
            "<li><span class=\"v {}\">{}</span>{}{} — {}</li>\n",
            status_class(l.status),
            status_word(l.status),
            if l.required {
                "<strong>required</strong>: "
            } else {
                ""
            },
            inline(&l.title),
            inline(&l.detail)
        ));
    }
    h.push_str("</ul>\n</section>\n");
}

/// A table, its rows flagged inside or outside and its numeric cells right-aligned.
fn table(h: &mut String, t: &Table) {
    h.push_str("<table>\n");
    if !t.caption.is_empty() {
        h.push_str(&format!("<caption>{}</caption>\n", inline(&t.caption)));
    }
    h.push_str("<tr>");
    for c in &t.header {
        h.push_str(&format!("<th>{}</th>", inline(c)));
    }
    h.push_str("</tr>\n");
    for (ri, r) in t.rows.iter().enumerate() {
        match t.flag(ri) {
            RowFlag::Outside => h.push_str("<tr class=\"out\">"),
            RowFlag::Inside => h.push_str("<tr class=\"in\">"),
            RowFlag::None => h.push_str("<tr>"),
        }
        for (i, c) in r.iter().enumerate() {
            let mut class = Vec::new();
            if t.numeric.get(i).copied().unwrap_or(false) {
                class.push("n");
            }
            if c.starts_with('✓') || c.starts_with('✗') {
                class.push("flag");
            }
            let attr = if class.is_empty() {
                String::new()
            } else {
                format!(" class=\"{}\"", class.join(" "))
            };
            h.push_str(&format!("<td{attr}>{}</td>", inline(c)));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table>\n");
}

/// An SVG file may start with an XML declaration or doctype, which must not appear inside HTML.
fn strip_prolog(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inline_markup_becomes_code_and_strong_and_text_stays_escaped() {
        assert_eq!(
            inline("see `a<b` and **no** here"),
            "see <code>a&lt;b</code> and <strong>no</strong> here"
        );
        assert_eq!(inline("a lone ` tick"), "a lone ` tick");
        assert_eq!(inline("x ** y"), "x ** y");
        assert_eq!(
            inline("Scenario `belt-use-90`"),
            "Scenario <code>belt-use-90</code>"
        );
    }
}
