//! Every list option takes one syntax, comma-separated, and its `--help` shows its default in it.

use crate::common::{kmpc, stderr};

/// `(subcommand, option, the default as --help shows it)` of every list option with a default.
const LIST_OPTIONS: [(&str, &str, &str); 4] = [
    ("analyze", "--sweep-cr", "20,30,40,50,60,70,80,90,100"),
    ("sweep", "--t-update", "0.1"),
    ("bench", "--scenarios", "45:15,30:22,20:30"),
    ("sweep", "--methods", "lhs-cr100,ll,ltf,ol1-cr100,ol2-cr100"),
];

#[test]
fn help_shows_list_defaults_comma_separated() {
    for (command, option, default) in LIST_OPTIONS {
        let out = kmpc(&[command, "--help"]);
        let help = String::from_utf8_lossy(&out.stdout);
        let at = help
            .find(&format!("{option} <"))
            .unwrap_or_else(|| panic!("kmpc {command} --help has no {option}"));
        let rest = &help[at..];
        let shown = rest[..rest.find("\n      --").unwrap_or(rest.len())].to_string();
        assert!(
            shown.contains(&format!("[default: {default}]")),
            "kmpc {command} {option}: {shown}"
        );
    }
}

#[test]
fn a_space_separated_list_is_refused_and_a_comma_separated_one_parses() {
    let spaced = kmpc(&["analyze", "--sweep-cr", "40", "70", "--help"]);
    assert!(!spaced.status.success());
    assert!(
        stderr(&spaced).contains("unexpected argument '70'"),
        "{}",
        stderr(&spaced)
    );
    // `--help` after a well-formed list: clap parsed the list and prints the help.
    let commas = kmpc(&["analyze", "--sweep-cr", "40,70", "--help"]);
    assert!(commas.status.success(), "{}", stderr(&commas));
}
