//! CLI output snapshots.

use std::process::Command;

fn codegraph(args: &[&str]) -> (String, String, i32) {
    let out = Command::new(env!("CARGO_BIN_EXE_codegraph"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run codegraph: {e}"));
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
        out.status.code().unwrap_or(-1),
    )
}

#[test]
fn demo_runs() {
    let (stdout, _stderr, code) = codegraph(&["demo"]);
    assert_eq!(code, 0);
    insta::assert_snapshot!(stdout);
}

#[test]
fn bad_usage_exits_2() {
    let (_, stderr, code) = codegraph(&["frobnicate"]);
    assert_eq!(code, 2);
    assert!(stderr.contains("unrecognized subcommand"), "{stderr}");
}
