//! The service's settings (the `serve` flags) and their defaults.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::limits;

/// Settings of the service (the `serve` flags).
#[derive(Clone, Debug)]
pub struct ServeConfig {
    pub addr: SocketAddr,
    pub data_dir: PathBuf,
    pub cache_mb: usize,
    pub session_ttl: Duration,
    pub max_upload_mb: usize,
    /// Allowed CORS origins; `*` allows any; empty sends no CORS headers.
    pub cors_origins: Vec<String>,
    pub token: Option<String>,
    pub extract_workers: usize,
    pub queue: usize,
    /// Time to the response head of one request (streams then go on).
    pub request_timeout: Duration,
    /// Create the demo session (the synthetic biped) when the store is empty.
    pub demo: bool,
    /// Jobs queued or running before submissions get 429.
    pub job_queue: usize,
    /// A job lease's life without renewal (a dead runner's job is taken over after it).
    pub job_lease: Duration,
    /// Hosts input URLs and callbacks may reach (see `fetch`); empty: none.
    pub allow_fetch: Vec<String>,
    /// Key of the HMAC-SHA256 signature on job callbacks.
    pub callback_secret: Option<String>,
    /// Sessions and jobs in object storage (`s3://bucket/prefix`, `file:///dir`)
    /// instead of `data_dir`, which then caches inputs and job results.
    pub store_url: Option<String>,
    /// Request, upload and job budgets.
    pub limits: limits::Limits,
    /// Input URLs fetched at once.
    pub max_fetches: usize,
    /// Header and idle timeouts, the connection cap, the shutdown deadline.
    pub connections: crate::service::http::ConnLimits,
}

/// The defaults of the settings: `ServeConfig::default()` and the `serve` flags both
/// read them here. Durations are written as the flags take them (see [`parse_duration`]).
pub struct Defaults {
    pub addr: &'static str,
    pub data_dir: &'static str,
    pub cache_mb: usize,
    pub session_ttl: &'static str,
    pub max_upload_mb: usize,
    pub extract_workers: usize,
    /// Threads of the async runtime (`serve --async-workers`; see [`super::runtime`]).
    pub async_workers: usize,
    pub queue: usize,
    pub request_timeout: &'static str,
    pub job_queue: usize,
    pub job_lease: &'static str,
    pub extract_timeout: &'static str,
    pub header_timeout: &'static str,
    pub keep_alive_timeout: &'static str,
    pub idle_timeout: &'static str,
    pub max_connections: usize,
    pub shutdown_timeout: &'static str,
    pub max_fetches: usize,
}

pub const DEFAULTS: Defaults = Defaults {
    addr: "127.0.0.1:8080",
    data_dir: "./shapeshift-data",
    cache_mb: 1024,
    session_ttl: "24h",
    max_upload_mb: 256,
    extract_workers: 1,
    async_workers: 1,
    queue: 16,
    request_timeout: "60s",
    job_queue: 64,
    job_lease: "30s",
    extract_timeout: "10m",
    header_timeout: "10s",
    // nginx's keepalive_timeout; clients' pools keep connections longer (reqwest 90 s)
    // and race a close, so not much shorter.
    keep_alive_timeout: "75s",
    // Longer than the request timeout: a response being computed moves no byte.
    idle_timeout: "120s",
    max_connections: 1024,
    // Below Kubernetes' default grace period of 30 s (deploy/ agrees).
    shutdown_timeout: "20s",
    // Each holds up to --max-upload-mb once its body is whole.
    max_fetches: 4,
};

/// A duration as the flags write it: a number and a unit (ms, s, m, h, d; seconds
/// without one): `90s`, `30m`, `24h`, `7d`.
pub fn parse_duration(s: &str) -> Result<Duration, String> {
    let s = s.trim();
    let (num, unit) = match s.find(|c: char| c.is_ascii_alphabetic()) {
        Some(i) => (&s[..i], &s[i..]),
        None => (s, "s"),
    };
    let n: f64 = num
        .parse()
        .map_err(|_| format!("'{s}': expected a number with s, m, h, d or ms"))?;
    let secs = match unit {
        "ms" => n / 1e3,
        "s" => n,
        "m" => n * 60.0,
        "h" => n * 3600.0,
        "d" => n * 86400.0,
        _ => return Err(format!("'{s}': unknown unit '{unit}' (ms, s, m, h, d)")),
    };
    if !(secs.is_finite() && secs > 0.0) {
        return Err(format!("'{s}': must be positive"));
    }
    Ok(Duration::from_secs_f64(secs))
}

fn default_duration(s: &str) -> Duration {
    parse_duration(s).expect("the defaults parse")
}

/// The defaults, without the demo session (`serve` makes one unless `--no-demo`).
impl Default for ServeConfig {
    fn default() -> Self {
        let d = &DEFAULTS;
        ServeConfig {
            addr: d.addr.parse().expect("the default address parses"),
            data_dir: PathBuf::from(d.data_dir),
            cache_mb: d.cache_mb,
            session_ttl: default_duration(d.session_ttl),
            max_upload_mb: d.max_upload_mb,
            cors_origins: Vec::new(),
            token: None,
            extract_workers: d.extract_workers,
            queue: d.queue,
            request_timeout: default_duration(d.request_timeout),
            demo: false,
            job_queue: d.job_queue,
            job_lease: default_duration(d.job_lease),
            allow_fetch: Vec::new(),
            callback_secret: None,
            store_url: None,
            limits: limits::Limits {
                extract_timeout: default_duration(d.extract_timeout),
                ..limits::Limits::DEFAULT
            },
            max_fetches: d.max_fetches,
            connections: crate::service::http::ConnLimits {
                header_timeout: default_duration(d.header_timeout),
                keep_alive_timeout: default_duration(d.keep_alive_timeout),
                idle_timeout: default_duration(d.idle_timeout),
                max_connections: d.max_connections,
                shutdown_timeout: default_duration(d.shutdown_timeout),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_parse_and_agree_with_the_limits() {
        let c = ServeConfig::default();
        assert_eq!(c.session_ttl, Duration::from_secs(86_400));
        assert_eq!(c.request_timeout, Duration::from_secs(60));
        assert_eq!(c.limits, limits::Limits::DEFAULT);
        assert_eq!(parse_duration("1.5m"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_duration("250ms"), Ok(Duration::from_millis(250)));
        assert!(parse_duration("0s").is_err() && parse_duration("3w").is_err());
    }
}
