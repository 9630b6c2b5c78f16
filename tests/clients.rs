//! The client packages' own suites against this build's `shapeshift` (each starts its
//! servers on 127.0.0.1 from `SHAPESHIFT_BIN`):
//! - clients/js: `node --test` (upload → ready, frames byte-equal to the server's f32,
//!   an aborted stream frees the solver, blends, jobs, callbacks, errors); and the
//!   types: openapi-typescript's output for api/openapi.yaml must equal the committed
//!   `src/schema.d.ts`, and `tsc` must pass over the package and its example;
//! - clients/python: pytest (the same cases, the contract's fields, and
//!   deploy/openjd/frames.yaml under `openjd check` and `openjd run`), and `mypy --strict`.
//!
//! Each runs under a time bound (`timeout`: 3–4 minutes, against ~10–25 s measured).
//! Each skips with a notice when its tools are missing (node; `cd clients/js && npm ci`;
//! a Python with `pip install -e 'clients/python[test]' openjd-cli`, or
//! `$SHAPESHIFT_PYTHON`), unless `SHAPESHIFT_REQUIRE_CLIENTS` is set (CI).

#[macro_use]
mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Skips (returns false) when `missing` says what is absent, unless CI requires it.
fn available(suite: &str, missing: Option<String>) -> bool {
    let Some(why) = missing else { return true };
    assert!(
        std::env::var_os("SHAPESHIFT_REQUIRE_CLIENTS").is_none(),
        "SHAPESHIFT_REQUIRE_CLIENTS is set but {why}"
    );
    notice!("NOTICE: {suite} skipped: {why}");
    false
}

/// Runs `cmd` in `dir` with this build as the server; fails with its output.
fn run(what: &str, dir: &Path, cmd: &mut Command) -> String {
    let out = cmd
        .current_dir(dir)
        .env("SHAPESHIFT_BIN", env!("CARGO_BIN_EXE_shapeshift"))
        .env("SHAPESHIFT_REQUIRE_CLIENTS", "1")
        .output()
        .unwrap_or_else(|e| panic!("{what}: cannot run: {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{what} failed:\n{stdout}\n{stderr}");
    stdout
}

/// `program` under coreutils' `timeout`: a suite that hangs is killed and fails.
fn bounded(seconds: u32, program: impl AsRef<std::ffi::OsStr>) -> Command {
    let mut c = Command::new("timeout");
    c.args(["--kill-after=10", &seconds.to_string()])
        .arg(program);
    c
}

fn command_works(program: &str, args: &[&str]) -> bool {
    Command::new(program)
        .args(args)
        .output()
        .is_ok_and(|o| o.status.success())
}

fn js_dir() -> PathBuf {
    root().join("clients/js")
}

#[test]
fn the_js_client_suite_passes_against_the_server() {
    let missing = (!command_works("node", &["--version"])).then(|| "node is not installed".into());
    if !available("JS client suite", missing) {
        return;
    }
    let out = run(
        "node --test (clients/js)",
        &js_dir(),
        bounded(180, "node").args(["--test", "--test-reporter=spec", "test/client.test.js"]),
    );
    notice!("{out}");
    assert!(out.contains("fail 0"), "{out}");
}

#[test]
fn the_js_types_are_the_contracts_and_check() {
    let bin = js_dir().join("node_modules/.bin");
    let missing = (!bin.join("openapi-typescript").exists() || !bin.join("tsc").exists())
        .then(|| "clients/js has no node_modules (cd clients/js && npm ci)".into());
    if !available("JS type check", missing) {
        return;
    }
    let tmp = tempfile::tempdir().unwrap();
    let fresh = tmp.path().join("schema.d.ts");
    run(
        "openapi-typescript",
        &js_dir(),
        bounded(60, bin.join("openapi-typescript"))
            .arg("../../api/openapi.yaml")
            .arg("--output")
            .arg(&fresh),
    );
    let committed = std::fs::read_to_string(js_dir().join("src/schema.d.ts")).unwrap();
    assert!(
        std::fs::read_to_string(&fresh).unwrap() == committed,
        "clients/js/src/schema.d.ts is not openapi-typescript's output for api/openapi.yaml: \
         run `npm run types` in clients/js and commit it"
    );
    run(
        "tsc (clients/js)",
        &js_dir(),
        bounded(120, bin.join("tsc")).args(["--project", "tsconfig.json"]),
    );
}

fn python() -> String {
    std::env::var("SHAPESHIFT_PYTHON").unwrap_or_else(|_| "python3".into())
}

#[test]
fn the_python_client_suite_passes_and_is_typed() {
    let py = python();
    let missing = (!command_works(
        &py,
        &["-c", "import shapeshift_client, numpy, pytest, mypy, yaml"],
    ))
    .then(|| format!("{py} lacks the package or its test tools (pip install -e 'clients/python[test]' openjd-cli)"));
    if !available("Python client suite", missing) {
        return;
    }
    let dir = root().join("clients/python");
    let out = run(
        "pytest (clients/python)",
        &dir,
        bounded(240, &py).args(["-m", "pytest", "-v", "-p", "no:cacheprovider"]),
    );
    notice!("{out}");
    assert!(
        !out.contains("SKIPPED"),
        "a Python client test skipped:\n{out}"
    );
    run(
        "mypy --strict (clients/python)",
        &dir,
        bounded(180, &py).args(["-m", "mypy", "--strict", "--no-incremental"]),
    );
}
