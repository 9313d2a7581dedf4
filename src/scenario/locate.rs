//! Source locations: a key path into a TOML document ([`KeyPath`], [`Seg`]), its dotted
//! name, and the line and column of the deepest part of it present in the text.

/// One step of a key path into a TOML document: `obstacle[3].radius` is
/// `[Key("obstacle"), Index(3), Key("radius")]`.
#[derive(Debug, Clone, PartialEq)]
pub enum Seg {
    Key(&'static str),
    Index(usize),
}

pub type KeyPath = Vec<Seg>;

/// The dotted name of a key path: `obstacle[3].radius`.
pub(super) fn path_string(p: &[Seg]) -> String {
    let mut s = String::new();
    for seg in p {
        match seg {
            Seg::Key(k) => {
                if !s.is_empty() {
                    s.push('.');
                }
                s.push_str(k);
            }
            Seg::Index(i) => s.push_str(&format!("[{i}]")),
        }
    }
    s
}

impl From<&'static str> for Seg {
    fn from(k: &'static str) -> Seg {
        Seg::Key(k)
    }
}
impl From<usize> for Seg {
    fn from(i: usize) -> Seg {
        Seg::Index(i)
    }
}

/// 1-based line and column of a byte offset into `text`.
pub(super) fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rfind('\n').map_or(offset, |nl| offset - nl - 1) + 1;
    (line, col)
}

/// Finds key paths in a TOML text (parsed once with `toml_edit`, which keeps spans).
pub(super) struct Locator<'a> {
    text: &'a str,
    doc: Option<toml_edit::Document<String>>,
}

impl<'a> Locator<'a> {
    pub(super) fn new(text: &'a str) -> Self {
        Locator { text, doc: toml_edit::Document::parse(text.to_string()).ok() }
    }

    /// Line and column of the deepest part of `path` present in the file.
    pub(super) fn find(&self, path: &[Seg]) -> (usize, usize) {
        let Some(doc) = &self.doc else { return (0, 0) };
        let mut best: Option<std::ops::Range<usize>> = doc.as_table().span();
        let mut item: Option<&toml_edit::Item> = None;
        let mut table: Option<&toml_edit::Table> = Some(doc.as_table());
        let mut value: Option<&toml_edit::Value> = None;
        for seg in path {
            match seg {
                Seg::Key(k) => {
                    let (key_span, next) = if let Some(t) = table {
                        (t.key(k).and_then(|key| key.span()), t.get(k))
                    } else if let Some(toml_edit::Value::InlineTable(t)) = value {
                        (t.key(k).and_then(|key| key.span()), None)
                    } else {
                        (None, None)
                    };
                    if key_span.is_none() && next.is_none() {
                        break;
                    }
                    if let Some(s) = key_span {
                        best = Some(s);
                    }
                    item = next;
                    table = item.and_then(|i| i.as_table());
                    value = item.and_then(|i| i.as_value());
                }
                Seg::Index(i) => {
                    if let Some(toml_edit::Item::ArrayOfTables(a)) = item {
                        let Some(t) = a.get(*i) else { break };
                        if let Some(s) = t.span() {
                            best = Some(s);
                        }
                        table = Some(t);
                        value = None;
                        item = None;
                    } else if let Some(toml_edit::Value::Array(a)) = value {
                        let Some(v) = a.get(*i) else { break };
                        if let Some(s) = v.span() {
                            best = Some(s);
                        }
                        value = Some(v);
                        table = None;
                    } else {
                        break;
                    }
                }
            }
        }
        best.map(|s| line_col(self.text, s.start)).unwrap_or((0, 0))
    }
}
