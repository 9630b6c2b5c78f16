//! The web viewer: `GET /` and `GET /viewer/{path}` serve the page in `web/`, embedded
//! in the binary so the release binary and the container image carry it (no CDN, no
//! build step). The page and its assets are open without the token: the page asks for
//! it and sends it with its API calls.

use std::sync::OnceLock;

use axum::body::Body;
use axum::extract::Path;
use axum::http::{header, HeaderMap, HeaderValue, Response, StatusCode};
use base64::Engine;
use sha2::{Digest, Sha256};

use super::ApiError;

/// One embedded file.
struct Asset {
    path: &'static str,
    content_type: &'static str,
    body: &'static [u8],
}

macro_rules! asset {
    ($path:literal, $ctype:expr) => {
        Asset {
            path: $path,
            content_type: $ctype,
            body: include_bytes!(concat!("../../../web/", $path)),
        }
    };
    ($path:literal, $ctype:expr, $file:literal) => {
        Asset {
            path: $path,
            content_type: $ctype,
            body: include_bytes!($file),
        }
    };
}

const JS: &str = "text/javascript; charset=utf-8";

/// The page's files; three.js is the npm package `three` 0.187.0 (MIT, web/vendor/three:
/// the core, OrbitControls, and GLTFLoader with the two utilities it imports),
/// and the service's client is the JS package's module (clients/js), the one client.
const ASSETS: &[Asset] = &[
    asset!("index.html", "text/html; charset=utf-8"),
    asset!("style.css", "text/css; charset=utf-8"),
    asset!("icon.svg", "image/svg+xml"),
    asset!("app.js", JS),
    asset!("api.js", JS),
    asset!("scene.js", JS),
    asset!("frames.js", JS),
    asset!("client/index.js", JS, "../../../clients/js/src/index.js"),
    asset!("vendor/three/three.module.js", JS),
    asset!("vendor/three/three.core.js", JS),
    asset!("vendor/three/OrbitControls.js", JS),
    asset!("vendor/three/loaders/GLTFLoader.js", JS),
    asset!("vendor/three/utils/BufferGeometryUtils.js", JS),
    asset!("vendor/three/utils/SkeletonUtils.js", JS),
    asset!("vendor/three/LICENSE", "text/plain; charset=utf-8"),
];

/// Entity tags (content hashes), computed once.
fn etags() -> &'static [HeaderValue] {
    static TAGS: OnceLock<Vec<HeaderValue>> = OnceLock::new();
    TAGS.get_or_init(|| {
        ASSETS
            .iter()
            .map(|a| {
                let digest = Sha256::digest(a.body);
                let tag = format!("\"{}\"", hex::encode(&digest[..12]));
                HeaderValue::from_str(&tag).expect("hex is a valid header value")
            })
            .collect()
    })
}

/// The page's policy: its own scripts and the import map (by hash) only, API calls to
/// this origin, downloads and screenshots as blobs.
fn content_security_policy() -> &'static HeaderValue {
    static CSP: OnceLock<HeaderValue> = OnceLock::new();
    CSP.get_or_init(|| {
        let page = std::str::from_utf8(ASSETS[0].body).expect("index.html is UTF-8");
        let hash = import_map(page)
            .map(|m| {
                let digest = Sha256::digest(m.as_bytes());
                format!(
                    " 'sha256-{}'",
                    base64::engine::general_purpose::STANDARD.encode(digest)
                )
            })
            .unwrap_or_default();
        let policy = format!(
            "default-src 'self'; script-src 'self'{hash}; img-src 'self' blob: data:; \
             connect-src 'self' blob:; style-src 'self'; object-src 'none'; base-uri 'none'"
        );
        HeaderValue::from_str(&policy).expect("policy is ASCII")
    })
}

/// The text of the page's `<script type="importmap">` element.
fn import_map(page: &str) -> Option<&str> {
    let open = r#"<script type="importmap">"#;
    let start = page.find(open)? + open.len();
    let len = page[start..].find("</script>")?;
    Some(&page[start..start + len])
}

fn serve(index: usize, headers: &HeaderMap) -> Response<Body> {
    let asset = &ASSETS[index];
    let tag = &etags()[index];
    let fresh = headers
        .get(header::IF_NONE_MATCH)
        .is_some_and(|given| given == tag);
    let mut r = Response::builder()
        .header(header::ETAG, tag)
        // Revalidate every time: a new binary serves a new page at once.
        .header(header::CACHE_CONTROL, "no-cache")
        .header(header::X_CONTENT_TYPE_OPTIONS, "nosniff");
    if index == 0 {
        r = r.header(header::CONTENT_SECURITY_POLICY, content_security_policy());
    }
    let r = if fresh {
        r.status(StatusCode::NOT_MODIFIED).body(Body::empty())
    } else {
        r.header(header::CONTENT_TYPE, asset.content_type)
            .body(Body::from(asset.body))
    };
    r.expect("static response parts are valid")
}

/// `GET /`: the page.
pub async fn page(headers: HeaderMap) -> Response<Body> {
    serve(0, &headers)
}

/// `GET /viewer/{path}`: one of the page's files.
pub async fn asset(
    Path(path): Path<String>,
    headers: HeaderMap,
) -> Result<Response<Body>, ApiError> {
    ASSETS
        .iter()
        .position(|a| a.path == path)
        .map(|i| serve(i, &headers))
        .ok_or_else(|| ApiError::not_found(format!("no viewer file '{path}'")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_page_and_every_file_it_names_are_embedded() {
        let page = std::str::from_utf8(ASSETS[0].body).unwrap();
        for a in ASSETS {
            assert!(!a.body.is_empty(), "{} is empty", a.path);
        }
        // Every `viewer/…` reference in the page and the modules is an embedded file.
        for a in ASSETS.iter().filter(|a| !a.path.starts_with("vendor/")) {
            let text = std::str::from_utf8(a.body).unwrap();
            for (i, _) in text.match_indices("viewer/") {
                let rest = &text[i + "viewer/".len()..];
                let end = rest.find(['"', '\'', ')', ' ']).unwrap();
                let name = &rest[..end];
                assert!(
                    ASSETS.iter().any(|x| x.path == name),
                    "{} names viewer/{name}, which is not embedded",
                    a.path
                );
            }
        }
        assert!(import_map(page).is_some_and(|m| m.contains("three.module.js")));
        assert!(content_security_policy()
            .to_str()
            .unwrap()
            .contains("'sha256-"));
    }
}
