//! The shape of `src/`, held by a test: every file's imports go down the layers listed in
//! [`LAYERS`] (never up, never sideways between two rooms of one layer), no two files
//! import each other round a circle, no file is longer than [`MAX_FILE_LINES`] and no
//! function (outside tests) longer than [`MAX_FN_LINES`]. `cargo test --test architecture
//! -- --nocapture` prints the layers with their files, bottom first.
//!
//! Imports are read from the code itself (`syn`): every path that starts with `crate::`,
//! `super::` or `self::` in a `use` or in an expression or type, outside `#[cfg(test)]`
//! items; a path resolves to the longest module prefix that is a file of `src/`. Doc
//! comments are text and are not read.

use proc_macro2::Span;
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use syn::spanned::Spanned;
use syn::visit::Visit;

const MAX_FILE_LINES: usize = 700;
const MAX_FN_LINES: usize = 120;

/// The rooms of `src/`, bottom layer first. A file belongs to the room with the longest
/// matching module prefix; a room may use the rooms of the layers below its own.
const LAYERS: &[&[&str]] = &[
    &["ids", "input", "par"],
    &["geometry"],
    &["scenario"],
    &["plan::apmodel"],
    &["plan::flyable"],
    &["plan::graph"],
    &["plan::search"],
    &["plan::rendezvous"],
    &["plan"],
    &["mission"],
    &["plandoc", "wire", "store"],
    &["upload"],
    &["vehicle"],
    &["link"],
    &["flight"],
    &["service"],
    &["api"],
    &["server"],
    &["testkit"],
    &["cli"],
    &["lib", "main"],
];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

/// Module path of a file: `src/plan/graph/voronoi.rs` is `plan::graph::voronoi`,
/// `src/plan/mod.rs` is `plan`, `src/lib.rs` is `lib`.
fn module_of(file: &Path) -> Vec<String> {
    let rel = file.strip_prefix(root()).expect("under src");
    let mut parts: Vec<String> = rel.iter().map(|p| p.to_string_lossy().to_string()).collect();
    let last = parts.pop().expect("a file name");
    let stem = last.trim_end_matches(".rs").to_string();
    if stem != "mod" {
        parts.push(stem);
    }
    parts
}

fn files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).expect("readable src") {
        let p = e.expect("entry").path();
        if p.is_dir() {
            files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Whether attributes mark an item as test-only (`#[cfg(test)]`, `#[test]`).
fn is_test(attrs: &[syn::Attribute]) -> bool {
    use quote::ToTokens;
    attrs.iter().any(|a| {
        a.path().is_ident("test")
            || (a.path().is_ident("cfg") && {
                let t = a.meta.to_token_stream().to_string().replace(' ', "");
                t.contains("test") && !t.contains("not(test")
            })
    })
}

/// What one file imports, and how long its functions are.
struct Reader {
    module: Vec<String>,
    /// Files this one declares as test-only (`#[cfg(test)] mod x;`), by name or `#[path]`.
    test_mods: Vec<String>,
    /// Paths used, as module paths from the crate root.
    paths: Vec<Vec<String>>,
    long_fns: Vec<(String, usize, usize)>,
}

fn lines(span: Span) -> (usize, usize) {
    (span.start().line, span.end().line)
}

impl Reader {
    /// A path's segments made absolute (from the crate root), if it is a crate path.
    fn absolute(&self, segs: &[String]) -> Option<Vec<String>> {
        let first = segs.first()?;
        match first.as_str() {
            "crate" => Some(segs[1..].to_vec()),
            "super" | "self" => {
                let mut base = self.module.clone();
                let mut rest = segs;
                // In `a/b.rs` (module a::b), `self` is a::b and `super` is a.
                while let Some(s) = rest.first() {
                    match s.as_str() {
                        "super" => {
                            base.pop();
                        }
                        "self" => {}
                        _ => break,
                    }
                    rest = &rest[1..];
                }
                base.extend(rest.iter().cloned());
                Some(base)
            }
            _ => None,
        }
    }

    fn record(&mut self, segs: Vec<String>) {
        if let Some(abs) = self.absolute(&segs) {
            self.paths.push(abs);
        }
    }

    fn use_tree(&mut self, prefix: &mut Vec<String>, tree: &syn::UseTree) {
        match tree {
            syn::UseTree::Path(p) => {
                prefix.push(p.ident.to_string());
                self.use_tree(prefix, &p.tree);
                prefix.pop();
            }
            syn::UseTree::Name(n) => {
                let mut v = prefix.clone();
                if n.ident != "self" {
                    v.push(n.ident.to_string());
                }
                self.record(v);
            }
            syn::UseTree::Rename(r) => {
                let mut v = prefix.clone();
                v.push(r.ident.to_string());
                self.record(v);
            }
            syn::UseTree::Glob(_) => self.record(prefix.clone()),
            syn::UseTree::Group(g) => {
                for t in &g.items {
                    self.use_tree(prefix, t);
                }
            }
        }
    }

    fn check_fn(&mut self, name: String, span: Span) {
        let (a, b) = lines(span);
        let n = b + 1 - a;
        if n > MAX_FN_LINES {
            self.long_fns.push((name, a, n));
        }
    }
}

impl<'ast> Visit<'ast> for Reader {
    fn visit_item(&mut self, i: &'ast syn::Item) {
        let attrs: &[syn::Attribute] = match i {
            syn::Item::Mod(m) => &m.attrs,
            syn::Item::Fn(f) => &f.attrs,
            syn::Item::Impl(x) => &x.attrs,
            syn::Item::Use(u) => &u.attrs,
            syn::Item::Struct(s) => &s.attrs,
            syn::Item::Enum(e) => &e.attrs,
            syn::Item::Const(c) => &c.attrs,
            syn::Item::Static(s) => &s.attrs,
            syn::Item::Trait(t) => &t.attrs,
            syn::Item::Macro(m) => &m.attrs,
            syn::Item::Type(t) => &t.attrs,
            _ => &[],
        };
        if is_test(attrs) {
            if let syn::Item::Mod(m) = i
                && m.content.is_none()
            {
                self.test_mods.push(path_attr(&m.attrs).unwrap_or_else(|| format!("{}.rs", m.ident)));
            }
            return;
        }
        syn::visit::visit_item(self, i);
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        self.use_tree(&mut Vec::new(), &u.tree);
    }

    fn visit_path(&mut self, p: &'ast syn::Path) {
        let segs: Vec<String> = p.segments.iter().map(|s| s.ident.to_string()).collect();
        if segs.len() > 1 {
            self.record(segs);
        }
        syn::visit::visit_path(self, p);
    }

    fn visit_item_fn(&mut self, f: &'ast syn::ItemFn) {
        self.check_fn(f.sig.ident.to_string(), f.span());
        syn::visit::visit_item_fn(self, f);
    }

    fn visit_impl_item_fn(&mut self, f: &'ast syn::ImplItemFn) {
        if is_test(&f.attrs) {
            return;
        }
        self.check_fn(f.sig.ident.to_string(), f.span());
        syn::visit::visit_impl_item_fn(self, f);
    }

    fn visit_trait_item_fn(&mut self, f: &'ast syn::TraitItemFn) {
        self.check_fn(f.sig.ident.to_string(), f.span());
        syn::visit::visit_trait_item_fn(self, f);
    }
}

/// The value of a `#[path = "..."]` attribute.
fn path_attr(attrs: &[syn::Attribute]) -> Option<String> {
    attrs.iter().find(|a| a.path().is_ident("path")).and_then(|a| match &a.meta {
        syn::Meta::NameValue(nv) => match &nv.value {
            syn::Expr::Lit(syn::ExprLit { lit: syn::Lit::Str(s), .. }) => Some(s.value()),
            _ => None,
        },
        _ => None,
    })
}

/// The file a module path lands in: the longest prefix that is a file of `src/`.
fn resolve(path: &[String], modules: &BTreeMap<Vec<String>, PathBuf>) -> Option<Vec<String>> {
    (1..=path.len()).rev().map(|n| path[..n].to_vec()).find(|p| modules.contains_key(p))
}

/// The room (and its layer) of a module: the longest listed prefix.
fn room_of(module: &[String]) -> Option<(String, usize)> {
    let mut best: Option<(String, usize, usize)> = None;
    for (layer, rooms) in LAYERS.iter().enumerate() {
        for r in *rooms {
            let parts: Vec<&str> = r.split("::").collect();
            let fits = parts.len() <= module.len() && parts.iter().zip(module).all(|(a, b)| a == b);
            if fits && best.as_ref().is_none_or(|b| parts.len() > b.2) {
                best = Some((r.to_string(), layer, parts.len()));
            }
        }
    }
    best.map(|(r, l, _)| (r, l))
}

struct Tree {
    modules: BTreeMap<Vec<String>, PathBuf>,
    /// File -> the files it imports.
    edges: BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
    long_fns: Vec<String>,
    long_files: Vec<String>,
    /// Files compiled only for tests (declared by a `#[cfg(test)] mod`): neither their
    /// imports nor their functions count.
    test_files: BTreeSet<Vec<String>>,
}

fn read_tree() -> Tree {
    let mut list = Vec::new();
    files(&root(), &mut list);
    list.sort();
    let modules: BTreeMap<Vec<String>, PathBuf> = list.iter().map(|f| (module_of(f), f.clone())).collect();
    let mut edges = BTreeMap::new();
    let mut long_fns = Vec::new();
    let mut long_files = Vec::new();
    let mut test_files = BTreeSet::new();
    let mut readers = Vec::new();
    for (m, f) in &modules {
        let text = std::fs::read_to_string(f).expect("readable");
        let n = text.lines().count();
        if n > MAX_FILE_LINES {
            long_files.push(format!("{} ({n} lines)", f.display()));
        }
        let ast = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let mut r = Reader { module: m.clone(), test_mods: Vec::new(), paths: Vec::new(), long_fns: Vec::new() };
        r.visit_file(&ast);
        // A `mod x;` in `a/b.rs` or `a/b/mod.rs` is `a/b/x.rs`; a `#[path]` is relative to the
        // declaring file's directory.
        let dir = f.parent().expect("a directory").to_path_buf();
        let own_dir = if f.file_name().is_some_and(|n| n == "mod.rs" || n == "lib.rs") {
            dir.clone()
        } else {
            dir.join(f.file_stem().expect("a stem"))
        };
        for t in &r.test_mods {
            for candidate in [dir.join(t), own_dir.join(t), own_dir.join(t.trim_end_matches(".rs")).join("mod.rs")] {
                if let Some((tm, _)) = modules.iter().find(|(_, p)| **p == candidate) {
                    test_files.insert(tm.clone());
                }
            }
        }
        readers.push((m.clone(), f.clone(), r));
    }
    for (m, f, r) in readers {
        if test_files.contains(&m) {
            continue;
        }
        for (name, line, len) in r.long_fns {
            long_fns.push(format!("{}:{line} fn {name} ({len} lines)", f.display()));
        }
        let to: BTreeSet<Vec<String>> = r
            .paths
            .iter()
            .filter_map(|p| resolve(p, &modules))
            .filter(|t| *t != m && !test_files.contains(t))
            .collect();
        edges.insert(m, to);
    }
    Tree { modules, edges, long_fns, long_files, test_files }
}

/// Strongly connected components with more than one file (Tarjan).
fn cycles(edges: &BTreeMap<Vec<String>, BTreeSet<Vec<String>>>) -> Vec<Vec<Vec<String>>> {
    struct S<'a> {
        edges: &'a BTreeMap<Vec<String>, BTreeSet<Vec<String>>>,
        index: BTreeMap<&'a Vec<String>, usize>,
        low: BTreeMap<&'a Vec<String>, usize>,
        stack: Vec<&'a Vec<String>>,
        on: BTreeSet<&'a Vec<String>>,
        next: usize,
        out: Vec<Vec<Vec<String>>>,
    }
    fn visit<'a>(s: &mut S<'a>, v: &'a Vec<String>) {
        s.index.insert(v, s.next);
        s.low.insert(v, s.next);
        s.next += 1;
        s.stack.push(v);
        s.on.insert(v);
        if let Some(ws) = s.edges.get(v) {
            for w in ws {
                let Some((w, _)) = s.edges.get_key_value(w) else { continue };
                if !s.index.contains_key(w) {
                    visit(s, w);
                    let l = s.low[w].min(s.low[v]);
                    s.low.insert(v, l);
                } else if s.on.contains(w) {
                    let l = s.index[w].min(s.low[v]);
                    s.low.insert(v, l);
                }
            }
        }
        if s.low[v] == s.index[v] {
            let mut comp = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on.remove(w);
                comp.push(w.clone());
                if w == v {
                    break;
                }
            }
            if comp.len() > 1 {
                comp.sort();
                s.out.push(comp);
            }
        }
    }
    let mut s = S {
        edges,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !s.index.contains_key(v) {
            visit(&mut s, v);
        }
    }
    s.out
}

fn name(m: &[String]) -> String {
    if m.is_empty() { "crate".into() } else { m.join("::") }
}

#[test]
fn every_file_has_a_room_and_imports_only_downwards() {
    let t = read_tree();
    let mut problems = Vec::new();
    for m in t.modules.keys().filter(|m| !t.test_files.contains(*m)) {
        if room_of(m).is_none() {
            problems.push(format!("{} is in no room of LAYERS", name(m)));
        }
    }
    for (from, tos) in &t.edges {
        let Some((fr, fl)) = room_of(from) else { continue };
        for to in tos {
            let Some((tr, tl)) = room_of(to) else { continue };
            if tr == fr {
                continue;
            }
            if tl >= fl {
                let way = if tl == fl { "sideways" } else { "up" };
                problems.push(format!(
                    "{} ({fr}, layer {fl}) imports {} ({tr}, layer {tl}): {way}",
                    name(from),
                    name(to)
                ));
            }
        }
    }
    for c in cycles(&t.edges) {
        problems.push(format!("import cycle: {}", c.iter().map(|m| name(m)).collect::<Vec<_>>().join(" <-> ")));
    }
    // The map, for the closing note and the README.
    for (layer, rooms) in LAYERS.iter().enumerate() {
        for r in *rooms {
            let files: Vec<String> = t
                .modules
                .keys()
                .filter(|m| room_of(m).is_some_and(|(x, _)| x == *r))
                .map(|m| m.last().cloned().unwrap_or_default())
                .collect();
            println!("layer {layer:>2} {r:<18} {} files: {}", files.len(), files.join(" "));
        }
    }
    assert!(problems.is_empty(), "{} problems:\n{}", problems.len(), problems.join("\n"));
}

#[test]
fn no_file_or_function_is_too_long() {
    let t = read_tree();
    let mut all = t.long_files.clone();
    all.extend(t.long_fns.iter().cloned());
    assert!(
        all.is_empty(),
        "longer than {MAX_FILE_LINES} lines per file or {MAX_FN_LINES} per function:\n{}",
        all.join("\n")
    );
}
