//! The report as a small document model — headings, paragraphs, notes, tables, figures — built
//! once and rendered to both HTML ([`super::html`]) and Markdown ([`super::markdown`]), so the two
//! never disagree.

/// A table of already formatted cells.
#[derive(Debug, Clone, Default)]
pub(crate) struct Table {
    pub(crate) caption: String,
    pub(crate) header: Vec<String>,
    pub(crate) rows: Vec<Vec<String>>,
    /// Right-align these columns (numbers).
    pub(crate) numeric: Vec<bool>,
    /// Per row: whether it is outside its interval (or fails its target), for the marking.
    pub(crate) flags: Vec<RowFlag>,
}

/// How a table row compares with its interval or target.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(crate) enum RowFlag {
    #[default]
    None,
    Inside,
    Outside,
}

impl RowFlag {
    /// From an inside/outside judgement (none without one).
    pub(crate) fn of(inside: Option<bool>) -> Self {
        match inside {
            Some(true) => RowFlag::Inside,
            Some(false) => RowFlag::Outside,
            None => RowFlag::None,
        }
    }
}

/// The text of an inside/outside cell, the same in every table.
pub(crate) fn inside_text(inside: Option<bool>) -> String {
    match inside {
        Some(true) => "✓ inside".into(),
        Some(false) => "✗ OUTSIDE".into(),
        None => "—".into(),
    }
}

impl Table {
    pub(crate) fn new(caption: impl Into<String>, header: &[&str]) -> Self {
        Table {
            caption: caption.into(),
            header: header.iter().map(|h| h.to_string()).collect(),
            rows: Vec::new(),
            numeric: header.iter().enumerate().map(|(i, _)| i > 0).collect(),
            flags: Vec::new(),
        }
    }
    pub(crate) fn row(&mut self, cells: Vec<String>) {
        self.row_flagged(cells, RowFlag::None);
    }
    /// A row marked inside or outside its interval.
    pub(crate) fn row_flagged(&mut self, cells: Vec<String>, flag: RowFlag) {
        self.flags.resize(self.rows.len(), RowFlag::None);
        self.rows.push(cells);
        self.flags.push(flag);
    }
    pub(crate) fn flag(&self, row: usize) -> RowFlag {
        self.flags.get(row).copied().unwrap_or_default()
    }
}

/// One line of the verdict panel.
#[derive(Debug, Clone)]
pub(crate) struct VerdictLine {
    pub(crate) status: Status,
    pub(crate) required: bool,
    pub(crate) title: String,
    pub(crate) detail: String,
}

#[derive(Debug, Clone)]
pub(crate) enum Block {
    Heading(u8, String),
    Para(String),
    /// Something the reader must know: a missing table, a caveat.
    Note(String),
    List(Vec<String>),
    Table(Table),
    /// An SVG by file name (inlined in HTML, linked from Markdown).
    Figure {
        file: String,
        caption: String,
    },
    /// A warning the reader must not miss (a synthetic run), at the top.
    Banner(String),
    /// The verdict panel: the overall verdict and one line per criterion.
    Verdicts {
        overall: Status,
        lines: Vec<VerdictLine>,
    },
    /// The table of contents: every level-2 and level-3 heading, linked.
    Toc,
    /// A paragraph of links to files beside the report (file, label).
    Links(Vec<(String, String)>),
}

/// The anchor of each heading, in document order: GitHub's slugs (lowercase, punctuation
/// dropped, spaces as hyphens, repeats numbered), so Markdown links work on GitHub too.
pub(crate) fn anchors(blocks: &[Block]) -> Vec<Option<String>> {
    let mut used: std::collections::HashMap<String, usize> = Default::default();
    blocks
        .iter()
        .map(|b| match b {
            Block::Heading(_, t) => {
                let base = slug(t);
                let n = used.entry(base.clone()).or_insert(0);
                let s = if *n == 0 {
                    base.clone()
                } else {
                    format!("{base}-{n}")
                };
                *n += 1;
                Some(s)
            }
            _ => None,
        })
        .collect()
}

/// GitHub's heading slug.
pub(crate) fn slug(text: &str) -> String {
    text.chars()
        .filter_map(|c| {
            if c.is_alphanumeric() || c == '-' || c == '_' {
                Some(c.to_lowercase().collect::<String>())
            } else if c == ' ' {
                Some("-".into())
            } else {
                None
            }
        })
        .collect()
}

/// The report being assembled, with the SVGs its figures refer to.
#[derive(Debug, Default)]
pub(crate) struct Document {
    pub(crate) title: String,
    pub(crate) blocks: Vec<Block>,
    /// (file name, SVG text) of the report's own figures.
    pub(crate) svgs: Vec<(String, String)>,
    /// SVGs already in the output folder that figures refer to (file name, SVG text).
    pub(crate) external_svgs: Vec<(String, String)>,
    /// What the data are (`NASS CDS 2005-2011`, `synthetic sample 2005-2011`), for the note
    /// each figure carries, so a standalone SVG says what it shows.
    pub(crate) data_label: String,
}

impl Document {
    /// A figure's note: the data, then what the figure needs said (n, the whiskers).
    pub(crate) fn figure_note(&self, what: &str) -> String {
        if self.data_label.is_empty() {
            what.to_string()
        } else if what.is_empty() {
            self.data_label.clone()
        } else {
            format!("{}; {what}", self.data_label)
        }
    }
    pub(crate) fn h(&mut self, level: u8, text: impl Into<String>) {
        self.blocks.push(Block::Heading(level, text.into()));
    }
    pub(crate) fn p(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Para(text.into()));
    }
    pub(crate) fn note(&mut self, text: impl Into<String>) {
        self.blocks.push(Block::Note(text.into()));
    }
    pub(crate) fn list(&mut self, items: Vec<String>) {
        if !items.is_empty() {
            self.blocks.push(Block::List(items));
        }
    }
    pub(crate) fn table(&mut self, t: Table) {
        self.blocks.push(Block::Table(t));
    }
    /// Add a figure drawn for the report.
    pub(crate) fn figure(&mut self, file: &str, svg: String, caption: impl Into<String>) {
        self.svgs.push((file.to_string(), svg));
        self.blocks.push(Block::Figure {
            file: file.to_string(),
            caption: caption.into(),
        });
    }
    /// Add a figure a stage wrote beside the report.
    pub(crate) fn external_figure(&mut self, file: &str, svg: String, caption: impl Into<String>) {
        self.external_svgs.push((file.to_string(), svg));
        self.blocks.push(Block::Figure {
            file: file.to_string(),
            caption: caption.into(),
        });
    }
    /// The SVG text of a figure file.
    pub(crate) fn svg(&self, file: &str) -> Option<&str> {
        self.svgs
            .iter()
            .chain(&self.external_svgs)
            .find(|(f, _)| f == file)
            .map(|(_, s)| s.as_str())
    }
}

/// How a criterion came out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    Pass,
    Fail,
    /// Could not be judged: its table is missing, or it has nothing to compare.
    Unavailable,
}

impl Status {
    pub fn as_str(self) -> &'static str {
        match self {
            Status::Pass => "pass",
            Status::Fail => "fail",
            Status::Unavailable => "unavailable",
        }
    }
}
