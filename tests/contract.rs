//! The served contract checked from outside by schemathesis (PyPI): every operation of
//! `/v1/openapi.yaml` with generated valid and invalid requests, every check (no 5xx,
//! statuses, content types and bodies as documented, schema-violating requests refused,
//! schema-valid ones accepted but where `tests/schemathesis/schemathesis.toml` says why
//! not). Skips with a notice when schemathesis is not installed, unless
//! `SHAPESHIFT_REQUIRE_SCHEMATHESIS=1` (CI), where it must run.

#[macro_use]
mod common;
#[path = "service/harness.rs"]
mod harness;

use std::process::Command;
use std::time::Duration;

use harness::*;

/// The installed script, or its entry point where scripts are not on PATH (a user
/// install by pip).
fn schemathesis() -> Option<Command> {
    let entry = "import sys; from schemathesis.cli import schemathesis; sys.argv[0] = 'schemathesis'; sys.exit(schemathesis())";
    let tries = [("schemathesis", vec![]), ("python3", vec!["-c", entry])];
    tries.into_iter().find_map(|(program, pre)| {
        let ok = Command::new(program)
            .args(&pre)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success());
        ok.then(|| {
            let mut c = Command::new(program);
            c.args(&pre);
            c
        })
    })
}

#[test]
fn schemathesis_finds_no_contract_violation() {
    let Some(mut run) = schemathesis() else {
        assert!(
            std::env::var_os("SHAPESHIFT_REQUIRE_SCHEMATHESIS").is_none(),
            "schemathesis is required (pip install schemathesis) but was not found"
        );
        notice!("NOTICE: schemathesis not installed (pip install schemathesis): skipped");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    // Small budgets: a schema-valid request may otherwise stream 100,000 frames.
    let mut s = Server::start(
        &tmp.path().join("data"),
        &["--max-frames", "64", "--max-animation-mb", "16"],
    );
    let c = client();
    let id = upload(&c, &s, &biped_objs(3, 40));
    wait_ready(&c, &s, &id, Duration::from_secs(120));
    let examples = std::env::var("SHAPESHIFT_SCHEMATHESIS_EXAMPLES").unwrap_or("100".into());
    let config = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/schemathesis/schemathesis.toml"
    );
    let out = run
        .args(["--config-file", config, "run"])
        .arg(s.url("/v1/openapi.yaml"))
        .args(["--checks", "all", "--phases", "examples,coverage,fuzzing"])
        .args(["--max-examples", &examples, "--seed", "1", "--workers", "1"])
        .args(["--no-color", "--request-timeout", "30"])
        .env("SHAPESHIFT_SESSION", &id)
        .current_dir(tmp.path())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let summary: Vec<&str> = text.lines().rev().take(8).collect();
    let summary: Vec<&str> = summary.into_iter().rev().collect();
    notice!("NOTICE: schemathesis: {}", summary.join(" | "));
    assert!(
        out.status.success(),
        "schemathesis failed:\n{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(s.running(), "the server died; log: {}", s.log_text());
    assert_eq!(c.get(s.url("/healthz")).send().unwrap().status(), 200);
}
