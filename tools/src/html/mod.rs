//! `report.html`: one self-contained page per output directory of `kmpc run`, `kmpc sweep`,
//! `kmpc soak` and `kmpc bench`, in the manner of criterion's reports. The page has the verdict,
//! the tables the command prints, its plots as inline SVG (the same SVG as the `.svg` files) and
//! relative links to the raw files beside it; no script, no style sheet or font from the network.
//!
//! [`Page`] builds the page (every text escaped); one module per report kind fills it.

mod bench;
mod chaos;
pub mod rebuild;
mod run;
mod soak;
mod sweep;

pub use bench::bench_report;
pub use run::{grid_report, run_report, RunFigures};
pub use soak::soak_report;
pub use sweep::{sweep_report, SweepTables};

use crate::output::write_atomically;
use anyhow::{Context, Result};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The report's file name in every output directory.
pub const REPORT_FILE: &str = "report.html";

/// A plot for the page: its caption, the `.svg` file it was written to (beside the page; `None`
/// when only inlined) and the SVG text itself.
#[derive(Debug, Clone)]
pub struct Figure {
    /// Caption under the plot.
    pub caption: String,
    /// File name of the same SVG in the output directory.
    pub file: Option<String>,
    /// The SVG (from [`crate::plot::write_svg`]).
    pub svg: String,
}

impl Figure {
    /// A figure written to `file` in the output directory.
    pub fn new(caption: impl Into<String>, file: &str, svg: String) -> Self {
        Self {
            caption: caption.into(),
            file: Some(file.to_string()),
            svg,
        }
    }
}

/// `text` with `&`, `<`, `>`, `"` and `'` escaped, for HTML text and attribute values.
pub fn escape(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

/// A file name as a relative URL: every byte but `A-Z a-z 0-9 - . _ ~` percent-encoded.
pub fn href(name: &str) -> String {
    let mut out = String::with_capacity(name.len());
    for b in name.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~".contains(&b) {
            out.push(char::from(b));
        } else {
            let _ = write!(out, "%{b:02X}");
        }
    }
    out
}

/// Style of every report: dark text on white, tables with rules, plots scaled to the page.
const STYLE: &str = "\
body{font-family:sans-serif;color:#111;background:#fff;margin:2em auto;max-width:1200px;padding:0 1em}
h1{font-size:1.6em}h2{font-size:1.3em;border-bottom:1px solid #999;margin-top:1.6em}
table{border-collapse:collapse;margin:.8em 0}caption{text-align:left;font-weight:bold;padding:.3em 0}
th,td{border:1px solid #999;padding:.2em .6em}td.n{text-align:right;font-variant-numeric:tabular-nums}
th{background:#eee}figure{margin:1em 0}figure svg{max-width:100%;height:auto;border:1px solid #ccc}
figcaption{font-size:.9em;color:#333}.pass{color:#fff;background:#00703c}.fail{color:#fff;background:#b00020}
.verdict{display:inline-block;padding:.2em .8em;font-weight:bold;border-radius:.2em}pre{background:#f4f4f4;padding:.6em;overflow-x:auto}";

/// An HTML page being built; [`Page::write`] puts it into an output directory.
#[derive(Debug)]
pub struct Page {
    title: String,
    body: String,
}

impl Page {
    /// A page titled `title` (also its first heading).
    pub fn new(title: &str) -> Self {
        let mut page = Self {
            title: title.to_string(),
            body: String::new(),
        };
        page.heading(1, title);
        page
    }

    /// A heading of `level` (1 to 3).
    pub fn heading(&mut self, level: u8, text: &str) {
        let level = level.clamp(1, 3);
        let _ = writeln!(self.body, "<h{level}>{}</h{level}>", escape(text));
    }

    /// A paragraph of text.
    pub fn paragraph(&mut self, text: &str) {
        let _ = writeln!(self.body, "<p>{}</p>", escape(text));
    }

    /// Preformatted text (the summary a command printed).
    pub fn preformatted(&mut self, text: &str) {
        let _ = writeln!(self.body, "<pre>{}</pre>", escape(text));
    }

    /// The verdict: PASS (green) or FAIL (red), with a line of explanation.
    pub fn verdict(&mut self, pass: bool, text: &str) {
        let (class, word) = if pass {
            ("pass", "PASS")
        } else {
            ("fail", "FAIL")
        };
        let _ = writeln!(
            self.body,
            "<p><span class=\"verdict {class}\" id=\"verdict\">{word}</span> {}</p>",
            escape(text)
        );
    }

    /// A table with a caption and a header (none when every name is empty); cells that parse as
    /// numbers are right-aligned.
    pub fn table<R: AsRef<[String]>>(&mut self, caption: &str, header: &[&str], rows: &[R]) {
        let _ = writeln!(self.body, "<table>\n<caption>{}</caption>", escape(caption));
        if header.iter().any(|h| !h.is_empty()) {
            self.body.push_str("<thead><tr>");
            for h in header {
                let _ = write!(self.body, "<th>{}</th>", escape(h));
            }
            self.body.push_str("</tr></thead>\n");
        }
        self.body.push_str("<tbody>\n");
        for row in rows {
            self.body.push_str("<tr>");
            for cell in row.as_ref() {
                let numeric = cell.trim().trim_end_matches('%').parse::<f64>().is_ok();
                let class = if numeric { " class=\"n\"" } else { "" };
                let _ = write!(self.body, "<td{class}>{}</td>", escape(cell));
            }
            self.body.push_str("</tr>\n");
        }
        self.body.push_str("</tbody>\n</table>\n");
    }

    /// A two-column table of `(name, value)` pairs.
    pub fn key_values(&mut self, caption: &str, pairs: &[(&str, String)]) {
        let rows: Vec<Vec<String>> = pairs
            .iter()
            .map(|(k, v)| vec![k.to_string(), v.clone()])
            .collect();
        self.table(caption, &["", ""], &rows);
    }

    /// A plot, inline, with its caption and a link to its `.svg` file.
    pub fn figure(&mut self, figure: &Figure) {
        self.body.push_str("<figure>\n");
        self.body.push_str(strip_xml_declaration(&figure.svg));
        let _ = write!(self.body, "\n<figcaption>{}", escape(&figure.caption));
        if let Some(file) = &figure.file {
            let _ = write!(
                self.body,
                " (<a href=\"{}\">{}</a>)",
                href(file),
                escape(file)
            );
        }
        self.body.push_str("</figcaption>\n</figure>\n");
    }

    /// A list of relative links `(target, text)` under a heading; the list has the id `id`.
    pub fn link_list(&mut self, heading: &str, id: &str, links: &[(String, String)]) {
        self.heading(2, heading);
        let _ = writeln!(self.body, "<ul id=\"{}\">", escape(id));
        for (target, text) in links {
            let _ = writeln!(
                self.body,
                "<li><a href=\"{}\">{}</a></li>",
                escape(target),
                escape(text)
            );
        }
        self.body.push_str("</ul>\n");
    }

    /// A list of relative links to the files of `dir` (not the report itself, nor hidden or
    /// temporary files), in name order.
    pub fn file_links(&mut self, dir: &Path) -> Result<()> {
        let mut names: Vec<String> = std::fs::read_dir(dir)
            .with_context(|| format!("cannot list {}", dir.display()))?
            .filter_map(|e| e.ok())
            .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
            .filter_map(|e| e.file_name().into_string().ok())
            .filter(|n| n != REPORT_FILE && !n.starts_with('.'))
            .collect();
        names.sort();
        let links: Vec<(String, String)> = names.into_iter().map(|n| (href(&n), n)).collect();
        self.link_list("Files", "files", &links);
        Ok(())
    }

    /// The whole page.
    pub fn render(&self) -> String {
        format!(
            "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
             <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
             <title>{}</title>\n<style>\n{STYLE}\n</style>\n</head>\n<body>\n{}</body>\n</html>\n",
            escape(&self.title),
            self.body
        )
    }

    /// Adds the links to `dir`'s files and writes the page to `dir/report.html` atomically (a
    /// temporary file renamed into place); returns its path.
    pub fn write(mut self, dir: &Path) -> Result<PathBuf> {
        self.file_links(dir)?;
        let path = dir.join(REPORT_FILE);
        let html = self.render();
        write_atomically(&path, |w| Ok(w.write_all(html.as_bytes())?))?;
        Ok(path)
    }
}

/// `svg` without a leading `<?xml ...?>` declaration (not allowed inside HTML).
fn strip_xml_declaration(svg: &str) -> &str {
    let s = svg.trim_start();
    match (s.starts_with("<?xml"), s.find("?>")) {
        (true, Some(end)) => s[end + 2..].trim_start(),
        _ => s,
    }
}

/// `v` with `digits` decimals, or `-` when absent.
pub fn fixed(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_string(), |v| format!("{v:.digits$}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_and_file_names_are_escaped() {
        assert_eq!(
            escape("a<b & \"c\" 'd'>"),
            "a&lt;b &amp; &quot;c&quot; &#39;d&#39;&gt;"
        );
        assert_eq!(href("map-ll tu0.1.svg"), "map-ll%20tu0.1.svg");
        let mut page = Page::new("<script>");
        page.table(
            "t",
            &["<h>"],
            &[vec!["1.5".to_string()], vec!["<x>".into()]],
        );
        let html = page.render();
        assert!(!html.contains("<script>"), "{html}");
        assert!(html.contains("<td class=\"n\">1.5</td>"));
        assert!(html.contains("<td>&lt;x&gt;</td>"));
    }

    #[test]
    fn the_page_is_written_whole_with_links_to_its_files() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("runs.csv"), "a\n").unwrap();
        std::fs::write(dir.path().join(".kmpc-x.tmp"), "").unwrap();
        let mut page = Page::new("t");
        page.figure(&Figure::new(
            "c",
            "p.svg",
            "<?xml version=\"1.0\"?>\n<svg></svg>".into(),
        ));
        let path = page.write(dir.path()).unwrap();
        let html = std::fs::read_to_string(path).unwrap();
        assert!(html.contains("<a href=\"runs.csv\">runs.csv</a>"));
        assert!(!html.contains(".kmpc-x.tmp") && !html.contains("<?xml"));
        assert!(html.contains("<figure>\n<svg></svg>"));
    }

    #[test]
    fn a_missing_directory_is_an_error_naming_it() {
        let err = Page::new("t")
            .write(Path::new("/nonexistent/kmpc-dir"))
            .unwrap_err();
        assert!(
            format!("{err:#}").contains("/nonexistent/kmpc-dir"),
            "{err:#}"
        );
    }
}
