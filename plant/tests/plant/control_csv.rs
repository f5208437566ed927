//! The control-file parser: columns in any order, and each refusal with its place and reason.

use kmpc_plant::control_csv::read_control_rows;

#[test]
fn columns_in_any_order_with_their_lines() {
    let text = "delta_f, t ,a_x\n0.01,0,1\n\n-0.02,0.5,-2\n";
    let parsed = read_control_rows(text.as_bytes(), "c.csv").unwrap();
    assert_eq!(parsed.rows, vec![(0.0, 1.0, 0.01), (0.5, -2.0, -0.02)]);
    assert_eq!(parsed.lines, vec![2, 4]);
}

#[test]
fn refusals_name_the_place_and_the_reason() {
    let cases = [
        ("t,a_x\n0,0\n", "c.csv:1: missing column `delta_f`"),
        ("t,a_x,delta_f,x\n0,0,0,0\n", "c.csv:1: unknown column `x`"),
        (
            "t,a_x,delta_f\n0,0,0\n0.5,abc,0\n",
            "c.csv:3: column `a_x`: `abc` is not a number",
        ),
        ("t,a_x,delta_f\n0,0,0\n0.5,0\n", "c.csv:3: malformed CSV"),
        ("t,a_x,delta_f\n", "c.csv: no control rows after the header"),
        ("", "c.csv:1: missing column `t`"),
    ];
    for (text, want) in cases {
        let err = read_control_rows(text.as_bytes(), "c.csv").unwrap_err();
        assert!(err.to_string().starts_with(want), "{text:?}: {err}");
    }
}
