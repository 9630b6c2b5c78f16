//! No import circle between the library's files (issue 37): each file's `use crate::…`,
//! `use super::…` and `use self::…` lines are read, every name resolved to the file
//! that defines it (through a module's `pub use` re-exports), and the files' graph must
//! have no cycle. A circle makes two files one unit that can be read, tested and
//! changed only together.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// A module path, `crate` first ("crate", "mms", "extract").
type ModPath = Vec<String>;

struct File {
    module: ModPath,
    /// Whether it is a module's façade (lib.rs, main.rs, mod.rs): names it re-exports
    /// are resolved on to their own files.
    facade: bool,
    /// The `use` paths, absolute, and whether each is a `pub use`.
    uses: Vec<(ModPath, bool)>,
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The module of `file` (relative to src/); the binary's files (main.rs and what it
/// declares: cli/) are their own crate, "bin".
fn module_of(rel: &Path) -> (ModPath, bool) {
    let parts: Vec<String> = rel
        .iter()
        .map(|s| s.to_string_lossy().trim_end_matches(".rs").to_string())
        .collect();
    let bin = parts[0] == "main" || parts[0] == "cli";
    let mut m = vec![if bin { "bin" } else { "crate" }.to_string()];
    let last = parts.last().unwrap().as_str();
    let facade = matches!(last, "lib" | "main" | "mod");
    m.extend(parts[..parts.len() - 1].iter().cloned());
    if !facade {
        m.push(last.to_string());
    }
    (m, facade)
}

/// The code of `text` a build of the library reads: comments dropped, and the test
/// module left out, since tests may use any fixture: a `#[cfg(test)] mod tests;` line
/// (its file is read on its own) or an inline `#[cfg(test)] mod tests { … }` (from it
/// on: at a file's end by habit).
fn library_code(text: &str) -> String {
    let mut out = Vec::new();
    let mut lines = text.lines().map(|l| l.split("//").next().unwrap_or(""));
    while let Some(line) = lines.next() {
        if line.trim() == "#[cfg(test)]" {
            match lines.next() {
                Some(next)
                    if next.trim_start().starts_with("mod ") && next.trim_end().ends_with(';') =>
                {
                    continue
                }
                _ => break,
            }
        }
        out.push(line);
    }
    out.join("\n")
}

/// The `use` statements of `code` (from `use` to `;`), and whether each is `pub`.
fn use_statements(code: &str) -> Vec<(String, bool)> {
    let mut out = Vec::new();
    let mut rest = code;
    while let Some(i) = rest.find("use ") {
        let before = &rest[..i];
        let line_start = before.rfind('\n').map_or(0, |k| k + 1);
        let prefix = before[line_start..].trim();
        let is_stmt = prefix.is_empty() || prefix.starts_with("pub");
        let Some(end) = rest[i..].find(';') else {
            break;
        };
        if is_stmt {
            out.push((
                rest[i + 4..i + end].trim().to_string(),
                prefix.starts_with("pub"),
            ));
        }
        rest = &rest[i + end + 1..];
    }
    out
}

/// The paths written out in `code` outside `use` lines (`&crate::interp::Skin`).
fn inline_paths(code: &str) -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for line in code
        .lines()
        .filter(|l| !l.trim_start().starts_with("use ") && !l.trim_start().starts_with("pub use "))
    {
        let mut rest = line;
        while let Some(i) = rest.find("crate::") {
            let tail = &rest[i..];
            let end = tail
                .find(|c: char| !(c.is_alphanumeric() || c == '_' || c == ':'))
                .unwrap_or(tail.len());
            out.push(
                tail[..end]
                    .split("::")
                    .filter(|s| !s.is_empty())
                    .map(String::from)
                    .collect(),
            );
            rest = &tail[end..];
        }
    }
    out
}

/// `a::{b, c::{d, e}}` → a::b, a::c::d, a::c::e (`as` renames and `self` dropped).
fn expand(tree: &str) -> Vec<Vec<String>> {
    // `X as Y` keeps X (marked before the spaces go).
    let tree = tree.split_whitespace().collect::<Vec<_>>().join(" ");
    let tree = tree.replace(" as ", "@");
    let tree: String = tree.chars().filter(|c| !c.is_whitespace()).collect();
    fn go(t: &str, prefix: &[String], out: &mut Vec<Vec<String>>) {
        if let Some(open) = t.find('{') {
            let head: Vec<String> = t[..open]
                .split("::")
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            let inner = &t[open + 1..t.len() - 1];
            let mut p = prefix.to_vec();
            p.extend(head);
            let (mut depth, mut start) = (0, 0);
            for (k, ch) in inner.char_indices() {
                match ch {
                    '{' => depth += 1,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        go(&inner[start..k], &p, out);
                        start = k + 1;
                    }
                    _ => {}
                }
            }
            go(&inner[start..], &p, out);
        } else if !t.is_empty() {
            let mut p = prefix.to_vec();
            let t = t.split('@').next().unwrap_or(t);
            p.extend(
                t.split("::")
                    .filter(|s| !s.is_empty() && *s != "self")
                    .map(String::from),
            );
            out.push(p);
        }
    }
    let mut out = Vec::new();
    go(&tree, &[], &mut out);
    out
}

/// `path` made absolute from `module`, the module of the file it is written in.
fn absolute(path: &[String], module: &ModPath) -> Option<ModPath> {
    let mut here: ModPath = module.clone();
    let mut segs = path.iter().peekable();
    match segs.peek().map(|s| s.as_str()) {
        Some("crate") => {
            here.truncate(1);
            segs.next();
        }
        Some("self") => {
            segs.next();
        }
        Some("super") => {
            // A file's `super` is its parent module; a façade's is its parent's.
            while segs.peek().map(|s| s.as_str()) == Some("super") {
                here.pop();
                segs.next();
            }
        }
        // A bare path starts at the module itself (a façade's `pub use child::X`, or
        // an outside crate, which then resolves to no file of ours).
        _ => {}
    }
    here.extend(segs.cloned());
    Some(here)
}

/// The file that defines the item at `path` (a module, or a name in one), followed
/// through façades' re-exports; `None` outside the crate's files.
fn resolve(files: &BTreeMap<ModPath, File>, path: &ModPath, depth: usize) -> Option<ModPath> {
    if depth > 16 {
        return None;
    }
    // The longest prefix that is a module.
    let k = (1..=path.len())
        .rev()
        .find(|&k| files.contains_key(&path[..k]))?;
    let module = path[..k].to_vec();
    let file = &files[&module];
    if k == path.len() || !file.facade {
        return Some(module);
    }
    let name = &path[k];
    for (u, public) in &file.uses {
        if *public && u.last() == Some(name) {
            if let Some(target) = resolve(files, u, depth + 1) {
                return Some(target);
            }
        }
    }
    Some(module)
}

fn graph() -> BTreeMap<ModPath, BTreeSet<ModPath>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    rust_files(&src, &mut paths);
    let mut files = BTreeMap::new();
    for path in paths {
        let (module, facade) = module_of(path.strip_prefix(&src).unwrap());
        let code = library_code(&std::fs::read_to_string(&path).unwrap());
        let uses = use_statements(&code)
            .into_iter()
            .flat_map(|(tree, public)| expand(&tree).into_iter().map(move |p| (p, public)))
            .chain(inline_paths(&code).into_iter().map(|p| (p, false)))
            .filter_map(|(p, public)| Some((absolute(&p, &module)?, public)))
            .collect();
        files.insert(
            module.clone(),
            File {
                module,
                facade,
                uses,
            },
        );
    }
    let mut edges: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
    for f in files.values() {
        let out = edges.entry(f.module.clone()).or_default();
        for (u, public) in &f.uses {
            // A façade's re-export is not its use of the file.
            if f.facade && *public {
                continue;
            }
            if let Some(target) = resolve(&files, u, 0) {
                if target != f.module {
                    out.insert(target);
                }
            }
        }
    }
    edges
}

/// The strongly connected groups of more than one file (Tarjan).
fn circles(edges: &BTreeMap<ModPath, BTreeSet<ModPath>>) -> Vec<Vec<ModPath>> {
    struct T<'a> {
        edges: &'a BTreeMap<ModPath, BTreeSet<ModPath>>,
        index: BTreeMap<&'a ModPath, (usize, usize)>,
        stack: Vec<&'a ModPath>,
        on: BTreeSet<&'a ModPath>,
        next: usize,
        out: Vec<Vec<ModPath>>,
    }
    fn visit<'a>(t: &mut T<'a>, v: &'a ModPath) {
        t.index.insert(v, (t.next, t.next));
        t.next += 1;
        t.stack.push(v);
        t.on.insert(v);
        for w in t.edges.get(v).into_iter().flatten() {
            if !t.index.contains_key(w) {
                visit(t, w);
                let low = t.index[w].1.min(t.index[v].1);
                t.index.get_mut(v).unwrap().1 = low;
            } else if t.on.contains(w) {
                let low = t.index[w].0.min(t.index[v].1);
                t.index.get_mut(v).unwrap().1 = low;
            }
        }
        if t.index[v].0 == t.index[v].1 {
            let mut group = Vec::new();
            while let Some(w) = t.stack.pop() {
                t.on.remove(w);
                group.push(w.clone());
                if w == v {
                    break;
                }
            }
            if group.len() > 1 {
                group.sort();
                t.out.push(group);
            }
        }
    }
    let mut t = T {
        edges,
        index: BTreeMap::new(),
        stack: Vec::new(),
        on: BTreeSet::new(),
        next: 0,
        out: Vec::new(),
    };
    for v in edges.keys() {
        if !t.index.contains_key(v) {
            visit(&mut t, v);
        }
    }
    t.out
}

/// Fails naming each circle of `edges`.
fn assert_none(edges: &BTreeMap<ModPath, BTreeSet<ModPath>>, what: &str) {
    let found: Vec<String> = circles(edges)
        .iter()
        .map(|c| {
            c.iter()
                .map(|m| m.join("::"))
                .collect::<Vec<_>>()
                .join(" ↔ ")
        })
        .collect();
    assert!(found.is_empty(), "{what} circles:\n{}", found.join("\n"));
}

#[test]
fn no_file_of_src_imports_a_file_that_imports_it_back() {
    assert_none(&graph(), "import");
}

#[test]
fn the_librarys_modules_import_one_way() {
    // The files' graph with each file taken as its top module (crate::mms::extract as
    // crate::mms): lib.rs's map, which has no arrow back.
    let mut modules: BTreeMap<ModPath, BTreeSet<ModPath>> = BTreeMap::new();
    for (file, targets) in graph() {
        let top = |m: &ModPath| m[..m.len().min(2)].to_vec();
        let out = modules.entry(top(&file)).or_default();
        out.extend(targets.iter().map(top).filter(|t| *t != top(&file)));
    }
    assert_none(&modules, "module");
}

#[test]
fn the_check_finds_a_circle_and_reads_grouped_imports() {
    assert_eq!(
        expand("super::{a::{B, c}, D as E, self}"),
        [
            vec!["super", "a", "B"],
            vec!["super", "a", "c"],
            vec!["super", "D"],
            vec!["super"]
        ]
    );
    let m = |s: &str| s.split("::").map(String::from).collect::<ModPath>();
    let mut edges = BTreeMap::new();
    edges.insert(m("crate::a"), BTreeSet::from([m("crate::b")]));
    edges.insert(m("crate::b"), BTreeSet::from([m("crate::c")]));
    edges.insert(m("crate::c"), BTreeSet::from([m("crate::a")]));
    edges.insert(m("crate::d"), BTreeSet::from([m("crate::a")]));
    assert_eq!(
        circles(&edges),
        [vec![m("crate::a"), m("crate::b"), m("crate::c")]]
    );
    // The graph of src/ is read at all: extract.rs uses the simplifier.
    assert!(graph()[&m("crate::mms::extract")].contains(&m("crate::mms::simplify")));
    // A test module in a file of its own hides nothing after it; an inline one is cut.
    let code = library_code("mod a;\n#[cfg(test)]\nmod tests;\nuse super::x;\n");
    assert!(code.contains("use super::x;"), "{code}");
    let code = library_code("use super::x;\n#[cfg(test)]\nmod tests {\n    use super::y;\n}\n");
    assert!(
        code.contains("use super::x;") && !code.contains("super::y"),
        "{code}"
    );
}
