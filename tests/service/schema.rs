//! The served contract as a checker: every JSON body the service tests receive is
//! validated against its response schema in api/openapi.yaml (JSON Schema 2020-12, as
//! OpenAPI 3.1 writes it), so the code and the contract cannot drift apart.
//!
//! A response is matched by its path (against the path templates) and status. Where a
//! path has several methods with a schema for that status, the body must match one of
//! them. An error status an operation does not list (401, 413, 503 `timeout`, … may come
//! from any route, as the contract says) is checked against the `Error` schema; a
//! success status or a path the contract does not have fails.

use std::sync::OnceLock;

use boon::{Compiler, SchemaIndex, Schemas};
use serde_json::Value;

const DOCUMENT: &str = "file:///openapi.json";

struct Operation {
    /// The template's segments; `None` for a `{parameter}`.
    segments: Vec<Option<String>>,
    method: String,
    status: String,
    schema: SchemaIndex,
}

struct Contract {
    schemas: Schemas,
    operations: Vec<Operation>,
    error: SchemaIndex,
}

fn contract() -> &'static Contract {
    static CONTRACT: OnceLock<Contract> = OnceLock::new();
    CONTRACT.get_or_init(|| {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/api/openapi.yaml");
        let text = std::fs::read_to_string(path).expect("api/openapi.yaml");
        let doc: Value = serde_norway::from_str(&text).expect("api/openapi.yaml is YAML");
        compile(doc)
    })
}

fn compile(doc: Value) -> Contract {
    let mut compiler = Compiler::new();
    compiler.set_default_draft(boon::Draft::V2020_12);
    compiler
        .add_resource(DOCUMENT, doc.clone())
        .expect("the contract as a resource");
    let mut schemas = Schemas::new();
    let mut at = |pointer: &str| {
        compiler
            .compile(&format!("{DOCUMENT}#{pointer}"), &mut schemas)
            .unwrap_or_else(|e| panic!("the schema at {pointer}: {e:#}"))
    };
    let error = at("/components/schemas/Error");
    let mut operations = Vec::new();
    for (template, item) in doc["paths"].as_object().expect("paths") {
        for (method, op) in item.as_object().expect("a path item") {
            let Some(responses) = op.get("responses").and_then(Value::as_object) else {
                continue;
            };
            for (status, response) in responses {
                // A response is written in place or as `$ref` to components/responses.
                let pointer = match response.get("$ref").and_then(Value::as_str) {
                    Some(r) => r.trim_start_matches('#').to_string(),
                    None => format!("/paths/{}/{method}/responses/{status}", token(template)),
                };
                let resolved = doc.pointer(&pointer).expect("a response's $ref resolves");
                if resolved
                    .pointer("/content/application~1json/schema")
                    .is_none()
                {
                    continue;
                }
                let schema = format!("{pointer}/content/application~1json/schema");
                operations.push(Operation {
                    segments: segments(template),
                    method: method.clone(),
                    status: status.clone(),
                    schema: at(&percent_encoded(&schema)),
                });
            }
        }
    }
    Contract {
        schemas,
        operations,
        error,
    }
}

/// `text` as a JSON-pointer token.
fn token(text: &str) -> String {
    text.replace('~', "~0").replace('/', "~1")
}

/// A JSON pointer as a URI fragment (a template's `{id}` has braces).
fn percent_encoded(pointer: &str) -> String {
    let mut out = String::new();
    for b in pointer.bytes() {
        if b.is_ascii_alphanumeric() || b"-._~/".contains(&b) {
            out.push(b as char);
        } else {
            out.push_str(&format!("%{b:02X}"));
        }
    }
    out
}

fn segments(template: &str) -> Vec<Option<String>> {
    template
        .split('/')
        .map(|s| (!s.starts_with('{')).then(|| s.to_string()))
        .collect()
}

fn matches(template: &[Option<String>], path: &str) -> bool {
    let parts: Vec<&str> = path.split('/').collect();
    parts.len() == template.len()
        && template
            .iter()
            .zip(&parts)
            .all(|(t, p)| t.as_deref().is_none_or(|t| t == *p))
}

/// Panics unless `body`, received from `path` with `status`, is what the contract says.
pub fn check(path: &str, status: u16, body: &Value) {
    let c = contract();
    let on_path: Vec<&Operation> = c
        .operations
        .iter()
        .filter(|op| matches(&op.segments, path))
        .collect();
    let status_text = status.to_string();
    let candidates: Vec<&Operation> = on_path
        .iter()
        .copied()
        .filter(|op| op.status == status_text)
        .collect();
    if candidates.is_empty() {
        assert!(
            status >= 400,
            "{status} from {path}: the contract has no JSON response for it"
        );
        if let Err(e) = c.schemas.validate(body, c.error) {
            panic!("{status} from {path} is not an Error: {e:#}\nbody: {body}");
        }
        return;
    }
    let mut failures = Vec::new();
    for op in &candidates {
        match c.schemas.validate(body, op.schema) {
            Ok(()) => return,
            Err(e) => failures.push(format!("{} {}: {e:#}", op.method, op.status)),
        }
    }
    panic!(
        "{status} from {path} does not match its schema in api/openapi.yaml:\n{}\nbody: {body}",
        failures.join("\n")
    );
}

/// How many (path, method, status) responses the contract gives a JSON schema.
pub fn json_responses() -> usize {
    contract().operations.len()
}
