//! Requests → the service's router, in process, over a store in a temporary folder with
//! one ready session: every request parser (query, JSON bodies, multipart uploads and
//! glb bodies, job specs) and the routes behind them. The first bytes pick the method,
//! the route and the content type; a line of query follows, then the body. Any request:
//! an answer below 500 (503 `timeout` aside), and every error is the JSON error shape.
#![no_main]

use std::sync::OnceLock;

use axum::body::Body;
use axum::http::{header, Method, Request};
use libfuzzer_sys::fuzz_target;
use shapeshift::service::{limits::Limits, Service, ServeConfig, Status};
use tower::ServiceExt;

const BOUNDARY: &str = "fuzz";

struct App {
    runtime: tokio::runtime::Runtime,
    router: axum::Router,
    session: String,
    _dir: tempfile::TempDir,
}

/// A multipart body of `pose` parts.
fn multipart(files: &[(String, Vec<u8>)]) -> Vec<u8> {
    let mut b = Vec::new();
    for (name, bytes) in files {
        b.extend_from_slice(
            format!("--{BOUNDARY}\r\nContent-Disposition: form-data; name=\"pose\"; filename=\"{name}\"\r\n\r\n").as_bytes(),
        );
        b.extend_from_slice(bytes);
        b.extend_from_slice(b"\r\n");
    }
    b.extend_from_slice(format!("--{BOUNDARY}--\r\n").as_bytes());
    b
}

/// A small synthetic biped's poses as OBJ files.
fn poses() -> Vec<(String, Vec<u8>)> {
    use shapeshift::mesh::export::obj_frame;
    use shapeshift::synth::{Character, CharacterKind, CharacterParams, JointPose, PoseRange};
    let c = Character::new(
        CharacterKind::Biped,
        &CharacterParams {
            resolution: 16,
            ..CharacterParams::default()
        },
    );
    let keys = [
        JointPose::rest(c.part_count()),
        c.random_pose(1, &PoseRange::default()),
        c.random_pose(2, &PoseRange::default()),
    ];
    let set = c.pose_set(&keys).expect("the synthetic biped");
    (0..keys.len())
        .map(|i| {
            (
                format!("p{i}.obj"),
                obj_frame(set.layout(), &set.uploaded_positions(set.pose(i))),
            )
        })
        .collect()
}

fn app() -> &'static App {
    static APP: OnceLock<App> = OnceLock::new();
    APP.get_or_init(|| {
        let dir = tempfile::tempdir().expect("a temporary folder");
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .enable_all()
            .build()
            .expect("a runtime");
        let config = ServeConfig {
            data_dir: dir.path().to_path_buf(),
            cache_mb: 64,
            max_upload_mb: 4,
            queue: 4,
            job_queue: 4,
            demo: false,
            limits: Limits {
                max_frames: 8,
                max_keys: 16,
                max_animation_bytes: 4 << 20,
                max_job_bytes: 16 << 20,
                extract_timeout: std::time::Duration::from_secs(2),
                ..Limits::default()
            },
            ..ServeConfig::default()
        };
        let service = runtime
            .block_on(Service::start(&config))
            .expect("the service starts");
        let router = service.router.clone();
        let req = Request::post("/v1/sessions")
            .header(
                header::CONTENT_TYPE,
                format!("multipart/form-data; boundary={BOUNDARY}"),
            )
            .body(Body::from(multipart(&poses())))
            .unwrap();
        let r = runtime.block_on(router.clone().oneshot(req)).unwrap();
        assert_eq!(r.status(), 202);
        let body = runtime
            .block_on(axum::body::to_bytes(r.into_body(), 1 << 20))
            .unwrap();
        let v: serde_json::Value = serde_json::from_slice(&body).unwrap();
        let session = v["id"].as_str().unwrap().to_string();
        let id = shapeshift::service::Id::parse(&session).unwrap();
        while service.state.sessions.get(id).unwrap().status() != Status::Ready {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        std::mem::forget(service); // its periodic tasks run for the process's life
        App {
            runtime,
            router,
            session,
            _dir: dir,
        }
    })
}

fuzz_target!(|data: &[u8]| {
    let app = app();
    let [m, route, ctype, rest @ ..] = data else {
        return;
    };
    let (query, body) = match rest.iter().position(|&b| b == b'\n') {
        Some(i) => (&rest[..i], &rest[i + 1..]),
        None => (rest, &[][..]),
    };
    let Ok(query) = std::str::from_utf8(query) else {
        return;
    };
    let method = [Method::GET, Method::POST, Method::DELETE][*m as usize % 3].clone();
    let s = &app.session;
    // DELETE goes to another id: the one session stays for the next inputs.
    let target = if method == Method::DELETE { "0123456789abcdef0123456789abcdef" } else { s };
    let path = match route % 12 {
        0 => "/v1/sessions".to_string(),
        1 => format!("/v1/sessions/{target}"),
        2 => format!("/v1/sessions/{s}/frames"),
        3 => format!("/v1/sessions/{s}/blend"),
        4 => format!("/v1/sessions/{s}/animation"),
        5 => format!("/v1/sessions/{s}/components"),
        6 => "/v1/jobs".to_string(),
        7 => format!("/v1/jobs/{target}"),
        8 => format!("/v1/jobs/{s}/result"),
        9 => "/healthz".to_string(),
        10 => "/metrics".to_string(),
        _ => String::new(),
    };
    let uri = if query.is_empty() { path } else { format!("{path}?{query}") };
    let content_type = match ctype % 6 {
        0 => None,
        1 => Some("application/json".to_string()),
        2 => Some(format!("multipart/form-data; boundary={BOUNDARY}")),
        3 => Some("model/gltf-binary".to_string()),
        4 => Some("model/gltf+json".to_string()),
        _ => Some("application/octet-stream".to_string()),
    };
    let mut req = Request::builder().method(method).uri(uri.as_str());
    if let Some(c) = content_type {
        req = req.header(header::CONTENT_TYPE, c);
    }
    let Ok(req) = req.body(Body::from(body.to_vec())) else {
        return; // not a valid URI: hyper would not have parsed it either
    };
    let r = app.runtime.block_on(app.router.clone().oneshot(req)).unwrap();
    let status = r.status().as_u16();
    let bytes = app
        .runtime
        .block_on(axum::body::to_bytes(r.into_body(), 256 << 20))
        .expect("a complete body");
    assert!(status < 500 || status == 503, "{status} for {uri}: {}", String::from_utf8_lossy(&bytes));
    if status >= 400 {
        let v: serde_json::Value = serde_json::from_slice(&bytes)
            .unwrap_or_else(|e| panic!("{status} for {uri}: not JSON ({e})"));
        assert!(v["error"]["code"].is_string() && v["error"]["message"].is_string(), "{v}");
    }
    // A session or job the input made is deleted again: the store stays small, so every
    // input runs against the same state (and as fast as the first).
    if status == 202 {
        let v: serde_json::Value = serde_json::from_slice(&bytes).expect("a 202 is JSON");
        let kind = if v.get("requests").is_some() { "jobs" } else { "sessions" };
        if let Some(id) = v["id"].as_str() {
            let req = Request::delete(format!("/v1/{kind}/{id}")).body(Body::empty()).unwrap();
            let r = app.runtime.block_on(app.router.clone().oneshot(req)).unwrap();
            let status = r.status();
            let body = app.runtime.block_on(axum::body::to_bytes(r.into_body(), 1 << 20));
            let text = body.map(|b| String::from_utf8_lossy(&b).into_owned()).unwrap_or_default();
            assert!(status.as_u16() < 500, "DELETE of a new {kind}: {status} {text}");
        }
    }
});
