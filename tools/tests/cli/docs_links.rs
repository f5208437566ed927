//! The documentation's links and commands: every relative link in `README.md` and `docs/*.md`
//! resolves to a file of the repository (and a `#anchor` to a heading of that file), no page
//! names a `.md` file the repository does not have, and every `kmpc <subcommand>` in a fenced
//! code block or an inline code span is one the `kmpc` binary accepts.
//!
//! Run alone with `cargo test -p kmpc-tools --test cli docs_links::`. No dependencies: a small
//! Markdown reader that knows fenced code blocks, code spans, inline links and images, and
//! reference definitions, which is all the pages use.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Component, Path, PathBuf};
use std::process::Command;

/// The repository root: the parent of this crate's directory.
fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("kmpc-tools lives one level below the repository root")
        .to_path_buf()
}

/// The pages under test: `README.md` and every `docs/*.md`, sorted.
fn pages(root: &Path) -> Vec<PathBuf> {
    let mut pages = vec![root.join("README.md")];
    let mut docs: Vec<PathBuf> = std::fs::read_dir(root.join("docs"))
        .expect("docs/ exists")
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "md"))
        .collect();
    docs.sort();
    pages.extend(docs);
    pages
}

/// One line of a page, split into prose (code spans removed) and code.
#[derive(Debug, PartialEq)]
enum Line {
    /// A line outside fenced code blocks: the text with its code spans blanked out, and the
    /// code spans themselves.
    Prose { text: String, spans: Vec<String> },
    /// A line inside a fenced code block.
    Code(String),
}

/// Splits a page into lines, knowing fenced code blocks (``` or ~~~, indented up to 3 spaces,
/// closed by a fence of the same character at least as long) and code spans.
fn lines(markdown: &str) -> Vec<(usize, Line)> {
    let mut out = Vec::new();
    let mut fence: Option<(char, usize)> = None;
    for (i, raw) in markdown.lines().enumerate() {
        let number = i + 1;
        let trimmed = raw.trim_start_matches(' ');
        let indent = raw.len() - trimmed.len();
        let fence_here = if indent <= 3 {
            ['`', '~'].into_iter().find_map(|c| {
                let n = trimmed.chars().take_while(|&x| x == c).count();
                (n >= 3).then_some((c, n))
            })
        } else {
            None
        };
        match (fence, fence_here) {
            (None, Some(open)) => fence = Some(open),
            (Some((c, n)), Some((c2, n2)))
                if c == c2 && n2 >= n && trimmed[n2..].trim().is_empty() =>
            {
                fence = None
            }
            (Some(_), _) => out.push((number, Line::Code(raw.to_string()))),
            (None, None) => {
                let (text, spans) = split_code_spans(raw);
                out.push((number, Line::Prose { text, spans }));
            }
        }
    }
    out
}

/// Blanks out the code spans of one line (a run of n backticks up to the next run of exactly n)
/// and returns the text and the spans' contents. An unmatched run is left as text.
fn split_code_spans(line: &str) -> (String, Vec<String>) {
    let chars: Vec<char> = line.chars().collect();
    let mut text = String::new();
    let mut spans = Vec::new();
    let mut i = 0;
    while i < chars.len() {
        if chars[i] != '`' {
            text.push(chars[i]);
            i += 1;
            continue;
        }
        let n = chars[i..].iter().take_while(|&&c| c == '`').count();
        let start = i + n;
        let mut j = start;
        let mut close = None;
        while j < chars.len() {
            if chars[j] == '`' {
                let m = chars[j..].iter().take_while(|&&c| c == '`').count();
                if m == n {
                    close = Some(j);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(j) => {
                spans.push(
                    chars[start..j]
                        .iter()
                        .collect::<String>()
                        .trim()
                        .to_string(),
                );
                text.extend(std::iter::repeat_n(' ', j + n - i));
                i = j + n;
            }
            None => {
                text.extend(&chars[i..start]);
                i = start;
            }
        }
    }
    (text, spans)
}

/// The link targets of one line of prose: inline links and images `[text](target "title")`,
/// `[text](<target>)`, and reference definitions `[label]: target`.
fn links_in(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let trimmed = text.trim_start();
    if trimmed.starts_with('[') {
        if let Some(end) = trimmed.find("]:") {
            if !trimmed[1..end].contains(']') {
                // `[label]: target` with nothing after the target but an optional title; prose
                // such as `[y, r]: x enters ...` is no definition.
                let mut rest = trimmed[end + 2..].split_whitespace();
                if let Some(target) = rest.next() {
                    let title = rest.collect::<Vec<_>>().join(" ");
                    if title.is_empty() || title.starts_with(['"', '\'', '(']) {
                        out.push(target.trim_matches(['<', '>']).to_string());
                        return out;
                    }
                }
            }
        }
    }
    let bytes = text.as_bytes();
    let mut i = 0;
    while let Some(k) = text[i..].find("](") {
        let open = i + k + 2;
        // The target runs to the `)` that balances the `(`.
        let mut depth = 1;
        let mut j = open;
        while j < bytes.len() {
            match bytes[j] {
                b'(' => depth += 1,
                b')' => {
                    depth -= 1;
                    if depth == 0 {
                        break;
                    }
                }
                _ => {}
            }
            j += 1;
        }
        let inner = text[open..j].trim();
        let target = if let Some(rest) = inner.strip_prefix('<') {
            rest.split('>').next().unwrap_or("")
        } else {
            inner.split_whitespace().next().unwrap_or("")
        };
        out.push(target.to_string());
        i = j.min(bytes.len());
    }
    out
}

/// Every link target of a page, with its line number.
fn extract_links(markdown: &str) -> Vec<(usize, String)> {
    lines(markdown)
        .into_iter()
        .flat_map(|(n, line)| match line {
            Line::Prose { text, .. } => links_in(&text).into_iter().map(|t| (n, t)).collect(),
            Line::Code(_) => Vec::new(),
        })
        .collect()
}

/// GitHub's anchor of a heading: lower case, punctuation other than `-` and `_` dropped,
/// spaces turned into `-`; code spans keep their text.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a page's ATX headings (`#` to `######`), with GitHub's `-1`, `-2` suffixes for
/// repeated headings.
fn anchors(markdown: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    // The fences as `lines` reads them; a heading's code spans count, so the raw line is used.
    let raw: Vec<&str> = markdown.lines().collect();
    for (number, line) in lines(markdown) {
        if !matches!(line, Line::Prose { .. }) {
            continue;
        }
        let t = raw[number - 1].trim_start();
        let hashes = t.chars().take_while(|&c| c == '#').count();
        if (1..=6).contains(&hashes) && t[hashes..].starts_with(' ') {
            let base = slug(&t[hashes..].replace('`', ""));
            let n = seen.entry(base.clone()).or_insert(0);
            out.insert(if *n == 0 {
                base.clone()
            } else {
                format!("{base}-{n}")
            });
            *n += 1;
        }
    }
    out
}

/// Joins a relative link to the directory of its page and removes `.` and `..`; `None` when it
/// climbs above the repository root.
fn resolve(root: &Path, page_dir: &Path, target: &str) -> Option<PathBuf> {
    let rel = page_dir.strip_prefix(root).ok()?.join(target);
    let mut parts: Vec<_> = Vec::new();
    for c in rel.components() {
        match c {
            Component::Normal(p) => parts.push(p.to_os_string()),
            Component::CurDir => {}
            Component::ParentDir => {
                parts.pop()?;
            }
            Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    Some(parts.iter().fold(root.to_path_buf(), |p, c| p.join(c)))
}

/// The problems of one page's links: a target outside the repository or missing, an anchor
/// that is no heading of its file. `read` returns a file's text (for anchors).
fn check_links(
    root: &Path,
    page: &Path,
    markdown: &str,
    read: &dyn Fn(&Path) -> Option<String>,
) -> Vec<String> {
    let mut problems = Vec::new();
    let name = page
        .strip_prefix(root)
        .unwrap_or(page)
        .display()
        .to_string();
    for (n, target) in extract_links(markdown) {
        if target.is_empty() {
            problems.push(format!("{name}:{n}: empty link target"));
            continue;
        }
        if target.contains("://") || target.starts_with("mailto:") {
            continue;
        }
        let (path, anchor) = match target.split_once('#') {
            Some((p, a)) => (p, Some(a)),
            None => (target.as_str(), None),
        };
        let file = if path.is_empty() {
            page.to_path_buf()
        } else if path.starts_with('/') {
            problems.push(format!(
                "{name}:{n}: `{target}` is an absolute path, not a link into the repository"
            ));
            continue;
        } else {
            match resolve(root, page.parent().unwrap(), path) {
                Some(f) => f,
                None => {
                    problems.push(format!(
                        "{name}:{n}: `{target}` points outside the repository"
                    ));
                    continue;
                }
            }
        };
        if !file.exists() {
            problems.push(format!("{name}:{n}: `{target}`: no such file"));
            continue;
        }
        if let Some(anchor) = anchor {
            let is_md = file.extension().is_some_and(|e| e == "md");
            if is_md {
                let text = read(&file).unwrap_or_default();
                if !anchors(&text).contains(anchor) {
                    problems.push(format!(
                        "{name}:{n}: `{target}`: no heading with anchor `#{anchor}`"
                    ));
                }
            }
        }
    }
    problems
}

/// Names of Markdown files mentioned anywhere on a page (prose, code spans, code blocks), such as
/// `DESIGN.md` or `docs/faults.md`.
fn md_mentions(markdown: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (i, line) in markdown.lines().enumerate() {
        for word in line.split(|c: char| !(c.is_alphanumeric() || "._/-".contains(c))) {
            // A sentence's full stop is no part of the name.
            let word = word
                .trim_start_matches("./")
                .trim_end_matches(['.', '-', '/']);
            if word.len() > 3 && word.ends_with(".md") && !word.starts_with('.') {
                out.push((i + 1, word.to_string()));
            }
        }
    }
    out
}

/// The `kmpc` subcommands a line of commands names: the word after `kmpc` (or `.../kmpc`, or
/// `kmpc --`), and the word after the `--` of `cargo run ... -p kmpc-tools -- ...`. Options
/// (`--help`) are not subcommands.
fn subcommands_in(line: &str) -> Vec<String> {
    let words: Vec<&str> = line
        .split_whitespace()
        .map(|w| w.trim_matches(['`', '(', ')', ';', ',']))
        .collect();
    let mut out = Vec::new();
    for (i, w) in words.iter().enumerate() {
        let next = if *w == "kmpc" || w.ends_with("/kmpc") {
            let mut j = i + 1;
            if words.get(j) == Some(&"--") {
                j += 1;
            }
            words.get(j)
        } else if *w == "kmpc-tools" && i > 0 && words[i - 1] == "-p" {
            words[i + 1..]
                .iter()
                .position(|x| *x == "--")
                .and_then(|p| words.get(i + 1 + p + 1))
        } else {
            None
        };
        if let Some(sub) = next {
            if sub.chars().next().is_some_and(|c| c.is_ascii_lowercase()) {
                out.push(sub.to_string());
            }
        }
    }
    out
}

/// Every subcommand named on a page: in fenced code blocks, and in code spans that start with
/// a command (`kmpc ...`, `target/release/kmpc ...`, `cargo run ...`).
fn named_subcommands(markdown: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in lines(markdown) {
        let found = match line {
            Line::Code(code) => subcommands_in(&code),
            Line::Prose { spans, .. } => spans
                .iter()
                .filter(|s| {
                    s.starts_with("kmpc ") || s.starts_with("target/") || s.starts_with("cargo ")
                })
                .flat_map(|s| subcommands_in(s))
                .collect(),
        };
        out.extend(found.into_iter().map(|s| (n, s)));
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let root = repo_root();
    let read = |p: &Path| std::fs::read_to_string(p).ok();
    let mut problems = Vec::new();
    let mut count = 0;
    for page in pages(&root) {
        let text = std::fs::read_to_string(&page).unwrap();
        count += extract_links(&text).len();
        problems.extend(check_links(&root, &page, &text, &read));
    }
    assert!(
        count > 20,
        "only {count} links found: is the extractor broken?"
    );
    assert!(
        problems.is_empty(),
        "broken links:\n{}",
        problems.join("\n")
    );
}

#[test]
fn no_page_names_a_markdown_file_the_repository_lacks() {
    let root = repo_root();
    let mut problems = Vec::new();
    for page in pages(&root) {
        let text = std::fs::read_to_string(&page).unwrap();
        let name = page.strip_prefix(&root).unwrap().display().to_string();
        for (n, md) in md_mentions(&text) {
            let exists = resolve(&root, page.parent().unwrap(), &md).is_some_and(|p| p.exists())
                || root.join(&md).exists()
                || root.join("docs").join(&md).exists();
            if !exists {
                problems.push(format!(
                    "{name}:{n}: `{md}` is not a file of the repository"
                ));
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn every_named_subcommand_is_a_real_one() {
    let root = repo_root();
    let mut named: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for page in pages(&root) {
        let text = std::fs::read_to_string(&page).unwrap();
        let name = page.strip_prefix(&root).unwrap().display().to_string();
        for (n, sub) in named_subcommands(&text) {
            named.entry(sub).or_default().push(format!("{name}:{n}"));
        }
    }
    assert!(
        named.contains_key("run"),
        "no `kmpc run` found in the pages: is the extractor broken?"
    );
    let mut problems = Vec::new();
    for (sub, places) in &named {
        let out = Command::new(env!("CARGO_BIN_EXE_kmpc"))
            .args([sub.as_str(), "--help"])
            .output()
            .unwrap();
        if !out.status.success() {
            problems.push(format!(
                "`kmpc {sub}` is not a subcommand (named at {})",
                places.join(", ")
            ));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The checker itself, on pages written here: it must find what is broken.
mod checker {
    use super::*;

    const PAGE: &str = "\
# Title

## The `kmpc run` section

See [the soak](docs/soak.md), [a missing page](docs/nothing.md) and ![a plot](plot.svg \"t\").
Inline code is no link: `[x](not-a-link.md)`; [web](https://example.org/x.md) is skipped.
[anchor ok](#the-kmpc-run-section), [anchor bad](#no-such-heading), [up](../../outside.md).
[ref]: docs/ref.md
[y, r]: x is prose, not a definition.

```sh
kmpc run --wake hybrid   # [in code](ignored.md)
cargo run --release --bin kmpc -- sweep --out x
cargo run --release -p kmpc-tools -- bench-ipc
target/release/kmpc frobnicate
```
Text with `kmpc soak --duration 10m` and `kmpc --help`.
";

    #[test]
    fn extracts_links_outside_code_only() {
        let targets: Vec<String> = extract_links(PAGE).into_iter().map(|(_, t)| t).collect();
        assert_eq!(
            targets,
            [
                "docs/soak.md",
                "docs/nothing.md",
                "plot.svg",
                "https://example.org/x.md",
                "#the-kmpc-run-section",
                "#no-such-heading",
                "../../outside.md",
                "docs/ref.md",
            ]
        );
    }

    #[test]
    fn reports_a_broken_link_a_broken_anchor_and_a_link_outside() {
        // A repository on disk with the page and three of the files it links to.
        let dir = tempfile::tempdir().unwrap();
        for (f, text) in [
            ("README.md", PAGE),
            ("docs/soak.md", "# x\n"),
            ("plot.svg", ""),
            ("docs/ref.md", ""),
        ] {
            let p = dir.path().join(f);
            std::fs::create_dir_all(p.parent().unwrap()).unwrap();
            std::fs::write(&p, text).unwrap();
        }
        let page = dir.path().join("README.md");
        let read = |p: &Path| std::fs::read_to_string(p).ok();
        let problems = check_links(dir.path(), &page, PAGE, &read);
        assert_eq!(problems.len(), 3, "{problems:#?}");
        assert!(
            problems[0].contains("docs/nothing.md`: no such file"),
            "{}",
            problems[0]
        );
        assert!(
            problems[1].contains("no heading with anchor `#no-such-heading`"),
            "{}",
            problems[1]
        );
        assert!(
            problems[2].contains("points outside the repository"),
            "{}",
            problems[2]
        );
    }

    #[test]
    fn finds_the_subcommands_of_command_lines() {
        let subs: Vec<String> = named_subcommands(PAGE)
            .into_iter()
            .map(|(_, s)| s)
            .collect();
        // The heading's code span `kmpc run` counts too.
        assert_eq!(
            subs,
            ["run", "run", "sweep", "bench-ipc", "frobnicate", "soak"]
        );
    }

    #[test]
    fn an_unknown_subcommand_is_refused_by_the_binary() {
        let out = Command::new(env!("CARGO_BIN_EXE_kmpc"))
            .args(["frobnicate", "--help"])
            .output()
            .unwrap();
        assert!(!out.status.success());
    }

    #[test]
    fn finds_markdown_names_and_heading_anchors() {
        let names: Vec<String> =
            md_mentions("see DESIGN.md section 2 and `docs/faults.md`, or DESIGN.md.")
                .into_iter()
                .map(|(_, s)| s)
                .collect();
        assert_eq!(names, ["DESIGN.md", "docs/faults.md", "DESIGN.md"]);
        let a = anchors(
            "# A b\n## A b\n```\n# not a heading\n```\n### Faults: watchdog, who may join\n",
        );
        assert_eq!(
            a,
            BTreeSet::from([
                "a-b".into(),
                "a-b-1".into(),
                "faults-watchdog-who-may-join".into()
            ])
        );
    }
}
