//! The container and the manifests agree with the binary: the Dockerfile builds with
//! README's build command, the image's healthcheck command exists, and the ConfigMap
//! only sets variables `shapeshift serve` reads.

use std::process::Command;

fn read(p: &str) -> String {
    std::fs::read_to_string(format!("{}/{p}", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

#[test]
fn the_dockerfile_builds_with_readmes_build_command() {
    let readme = read("README.md");
    let docker = read("Dockerfile");
    let build = readme
        .lines()
        .find(|l| l.starts_with("cargo build --release"))
        .expect("README gives a release build command");
    let run = docker
        .lines()
        .find(|l| l.starts_with("RUN cargo build"))
        .expect("the Dockerfile builds with cargo");
    assert_eq!(run.trim_start_matches("RUN ").trim(), build.trim());
    assert!(
        docker.contains("USER 10001"),
        "the runtime image is not root"
    );
    assert!(docker.contains("HEALTHCHECK"));
}

#[test]
fn the_configmap_sets_only_variables_serve_reads() {
    let help = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(["serve", "--help"])
        .output()
        .unwrap();
    let help = String::from_utf8_lossy(&help.stdout);
    let cm = read("deploy/configmap.yaml");
    let keys: Vec<&str> = cm
        .lines()
        .filter_map(|l| l.trim().split_once(':').map(|(k, _)| k))
        .filter(|k| k.starts_with("SHAPESHIFT_"))
        .collect();
    assert!(keys.len() >= 5, "{keys:?}");
    for k in keys {
        assert!(
            help.contains(&format!("env: {k}")),
            "serve does not read {k}"
        );
    }
    let secret = read("deploy/secret.yaml");
    assert!(secret.contains("SHAPESHIFT_TOKEN") && help.contains("env: SHAPESHIFT_TOKEN"));
}

#[test]
fn the_healthcheck_command_fails_without_a_server_and_passes_with_one() {
    // Nothing listens on this port (bound, then released).
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let st = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args(["healthcheck", "--addr", &format!("127.0.0.1:{port}")])
        .output()
        .unwrap();
    assert!(!st.status.success());
    let tmp = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
        .args([
            "serve",
            "--no-demo",
            "--addr",
            &format!("127.0.0.1:{port}"),
            "--data-dir",
        ])
        .arg(tmp.path())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t = std::time::Instant::now();
    let ok = loop {
        let st = Command::new(env!("CARGO_BIN_EXE_shapeshift"))
            .args(["healthcheck", "--addr", &format!("127.0.0.1:{port}")])
            .output()
            .unwrap();
        if st.status.success() {
            break true;
        }
        if t.elapsed() > std::time::Duration::from_secs(60) {
            break false;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let _ = child.kill();
    let _ = child.wait();
    assert!(ok, "healthcheck never passed");
}
