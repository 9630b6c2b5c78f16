//! `shapeshift client`: scripts and render farms against a running service (reqwest,
//! blocking): upload poses, wait for a session, fetch frames, submit a job and wait.

use std::io::{IsTerminal, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use reqwest::blocking::{multipart, Client, RequestBuilder, Response};
use serde_json::Value;

/// Flags of `client`.
#[derive(clap::Args, Clone, Debug)]
pub struct ClientArgs {
    /// The service.
    #[arg(long, env = "SHAPESHIFT_URL", default_value = "http://127.0.0.1:8080")]
    pub url: String,
    /// Bearer token, if the service requires one.
    #[arg(long, env = "SHAPESHIFT_TOKEN", hide_env_values = true)]
    pub token: Option<String>,
    /// Give up waiting after this many seconds.
    #[arg(long, default_value_t = 3600)]
    pub timeout: u64,
    #[command(subcommand)]
    pub command: ClientCommand,
}

#[derive(clap::Subcommand, Clone, Debug)]
pub enum ClientCommand {
    /// Upload pose files (one session); prints the session id.
    Upload {
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Session options as name=value (reference, method, levels, anim_times, …).
        #[arg(long = "option", value_name = "NAME=VALUE")]
        options: Vec<String>,
        /// Wait until the session is ready.
        #[arg(long)]
        wait: bool,
    },
    /// Wait until a session is ready; prints its JSON.
    Wait { session: String },
    /// Fetch in-betweens of two poses into a file (as they stream).
    Frames {
        session: String,
        #[arg(long)]
        from: usize,
        #[arg(long)]
        to: usize,
        #[arg(long)]
        count: Option<usize>,
        #[arg(long, allow_negative_numbers = true)]
        deltas: Option<String>,
        #[arg(long, default_value = "mms")]
        method: String,
        /// f32, ndjson or glb.
        #[arg(long, default_value = "f32")]
        format: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Submit a job (a JSON file with a list of requests, see api/openapi.yaml), wait
    /// for it and download its result tar.
    Job {
        session: String,
        /// JSON file: an array of requests, or {"requests": [...]}.
        #[arg(long)]
        requests: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

struct Api {
    http: Client,
    base: String,
    token: Option<String>,
    limit: Duration,
}

impl Api {
    fn req(&self, r: RequestBuilder) -> Result<Response> {
        let r = match &self.token {
            Some(t) => r.bearer_auth(t),
            None => r,
        };
        let resp = r.send().context("cannot reach the service")?;
        if resp.status().is_success() {
            return Ok(resp);
        }
        let status = resp.status();
        let body: Value = resp.json().unwrap_or(Value::Null);
        let msg = body["error"]["message"].as_str().unwrap_or("(no message)");
        bail!("{status}: {msg}");
    }

    fn get_json(&self, path: &str) -> Result<Value> {
        Ok(self
            .req(self.http.get(format!("{}{path}", self.base)))?
            .json()?)
    }

    /// Polls `path` until `done(v)` (an `Err` ends it), showing `progress` on a TTY.
    fn poll(&self, path: &str, what: &str, done: impl Fn(&Value) -> Result<bool>) -> Result<Value> {
        let t = Instant::now();
        let tty = std::io::stderr().is_terminal();
        loop {
            let v = self.get_json(path)?;
            if done(&v)? {
                if tty {
                    eprintln!();
                }
                return Ok(v);
            }
            if tty {
                let f = v["progress"]["fraction"].as_f64().unwrap_or(0.0);
                let stage = v["progress"]["stage"]
                    .as_str()
                    .unwrap_or(v["status"].as_str().unwrap_or(""));
                eprint!("\r{what}: {stage} {:>3.0}%   ", f * 100.0);
                let _ = std::io::stderr().flush();
            }
            if t.elapsed() > self.limit {
                bail!("{what}: not done after {} s", self.limit.as_secs());
            }
            std::thread::sleep(Duration::from_millis(200));
        }
    }

    fn wait_session(&self, id: &str) -> Result<Value> {
        self.wait_for("session", &format!("/v1/sessions/{id}"), id, "ready")
    }

    /// Polls `path` until its status is `done` (an error if `failed`).
    fn wait_for(&self, kind: &str, path: &str, id: &str, done: &str) -> Result<Value> {
        self.poll(path, &format!("{kind} {id}"), |v| {
            match v["status"].as_str() {
                Some(s) if s == done => Ok(true),
                Some("failed") => bail!("{kind} {id} failed: {}", v["error"]),
                _ => Ok(false),
            }
        })
    }
}

fn save(mut r: Response, out: &Path) -> Result<u64> {
    // Written under a temporary name and renamed: never a half file at `out`.
    let tmp = out.with_extension(format!("part{}", std::process::id()));
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("{}: cannot create", tmp.display()))?;
    let n = r.copy_to(&mut f).context("download interrupted")?;
    f.sync_all()?;
    std::fs::rename(&tmp, out).with_context(|| format!("{}: cannot write", out.display()))?;
    Ok(n)
}

pub fn run(args: &ClientArgs) -> Result<()> {
    let api = Api {
        http: Client::builder().timeout(None).build()?,
        base: args.url.trim_end_matches('/').to_string(),
        token: args.token.clone().filter(|t| !t.is_empty()),
        limit: Duration::from_secs(args.timeout),
    };
    match &args.command {
        ClientCommand::Upload {
            files,
            options,
            wait,
        } => upload(&api, files, options, *wait),
        ClientCommand::Wait { session } => {
            println!("{}", api.wait_session(session)?);
            Ok(())
        }
        ClientCommand::Frames {
            session,
            from,
            to,
            count,
            deltas,
            method,
            format,
            out,
        } => {
            let mut q = format!("from={from}&to={to}&method={method}&format={format}");
            match (count, deltas) {
                (Some(n), None) => q.push_str(&format!("&count={n}")),
                (None, Some(d)) => q.push_str(&format!("&deltas={d}")),
                _ => bail!("give --count or --deltas"),
            }
            frames(&api, session, &q, out)
        }
        ClientCommand::Job {
            session,
            requests,
            out,
        } => job(&api, session, requests, out),
    }
}

/// `client upload`: the files as a multipart upload; prints the session id.
fn upload(api: &Api, files: &[PathBuf], options: &[String], wait: bool) -> Result<()> {
    let mut form = multipart::Form::new();
    for f in files {
        let bytes = std::fs::read(f).with_context(|| format!("{}: cannot read", f.display()))?;
        let name = f
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let part = multipart::Part::bytes(bytes).file_name(name);
        // A .bin next to a .gltf is an external buffer, named by its URI.
        let field = if f.extension().is_some_and(|e| e == "bin") {
            "buffer"
        } else {
            "pose"
        };
        form = form.part(field, part);
    }
    for o in options {
        let (k, v) = o
            .split_once('=')
            .with_context(|| format!("--option {o}: expected NAME=VALUE"))?;
        form = form.text(k.to_string(), v.to_string());
    }
    let v: Value = api
        .req(
            api.http
                .post(format!("{}/v1/sessions", api.base))
                .multipart(form),
        )?
        .json()?;
    let id = v["id"].as_str().context("no id in the answer")?.to_string();
    if wait {
        let v = api.wait_session(&id)?;
        eprintln!(
            "session {id} ready: {} components",
            v["stats"]["components"]
        );
    }
    println!("{id}");
    Ok(())
}

/// `client frames`: waits for the session, saves the frames of query `q` to `out`.
fn frames(api: &Api, session: &str, q: &str, out: &Path) -> Result<()> {
    api.wait_session(session)?;
    let r = api.req(
        api.http
            .get(format!("{}/v1/sessions/{session}/frames?{q}", api.base)),
    )?;
    let frames = r
        .headers()
        .get("x-frame-count")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("?")
        .to_string();
    let n = save(r, out)?;
    eprintln!("{frames} frames, {n} bytes → {}", out.display());
    Ok(())
}

/// `client job`: submits the requests file as a job, waits, saves the result tar.
fn job(api: &Api, session: &str, requests: &Path, out: &Path) -> Result<()> {
    let text =
        std::fs::read(requests).with_context(|| format!("{}: cannot read", requests.display()))?;
    let v: Value = serde_json::from_slice(&text)
        .with_context(|| format!("{}: not JSON", requests.display()))?;
    let list = if v.is_array() {
        v
    } else {
        v["requests"].clone()
    };
    let body = serde_json::json!({"session": session, "requests": list});
    let job: Value = api
        .req(api.http.post(format!("{}/v1/jobs", api.base)).json(&body))?
        .json()?;
    let id = job["id"]
        .as_str()
        .context("no job id in the answer")?
        .to_string();
    eprintln!("job {id} accepted");
    api.wait_for("job", &format!("/v1/jobs/{id}"), &id, "done")?;
    let r = api.req(api.http.get(format!("{}/v1/jobs/{id}/result", api.base)))?;
    let n = save(r, out)?;
    eprintln!("job {id} done: {n} bytes → {}", out.display());
    println!("{id}");
    Ok(())
}
