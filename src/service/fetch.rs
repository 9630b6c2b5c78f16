//! Outbound HTTP (input URLs, job callbacks) that cannot be turned into a probe of the
//! service's own network: only hosts `--allow-fetch` names; a host allowed by pattern
//! (`*`, `*.example.com`, a name) must resolve to public addresses only — private,
//! loopback, link-local, unspecified, multicast and documentation ranges are refused
//! after DNS resolution — while an IP literal listed explicitly is allowed as written.
//! The connection goes to the address that was checked (no second lookup to rebind),
//! redirects are followed by hand and each hop is checked again; sizes and times are
//! bounded.

use std::net::{IpAddr, SocketAddr};
use std::sync::Arc;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncSeekExt, AsyncWriteExt};

use super::error::ServiceError;

/// Who may be fetched.
#[derive(Clone, Debug, Default)]
pub struct FetchPolicy {
    /// Host names, `*.suffix` patterns, `*`, or IP literals.
    pub allow: Vec<String>,
    pub max_bytes: usize,
    pub timeout: Duration,
    /// Fetches running at once (`--max-fetches`); others wait for a slot.
    pub slots: Option<Arc<tokio::sync::Semaphore>>,
    /// Where bodies are written while they arrive (a body is held in memory only once
    /// whole and within `max_bytes`); none: the system's temporary directory.
    pub spool: Option<std::path::PathBuf>,
}

const MAX_REDIRECTS: usize = 5;

/// Time for one fetch (an input URL, a callback), connection to last byte.
pub const FETCH_TIMEOUT: std::time::Duration = std::time::Duration::from_secs(30);

fn refused(msg: String) -> ServiceError {
    ServiceError::FetchRefused(msg)
}

/// Why `ip` is not a public address, if it is not.
pub fn non_public(ip: IpAddr) -> Option<&'static str> {
    match ip {
        IpAddr::V4(v) => {
            let o = v.octets();
            if v.is_loopback() {
                Some("a loopback address")
            } else if v.is_private() || (o[0] == 100 && (o[1] & 0xc0) == 64) {
                Some("a private address")
            } else if v.is_link_local() {
                Some("a link-local address")
            } else if v.is_unspecified() || v.is_broadcast() || v.is_multicast() || o[0] == 0 {
                Some("not a unicast address")
            } else if v.is_documentation() || o[0] >= 240 {
                Some("a reserved address")
            } else {
                None
            }
        }
        IpAddr::V6(v) => {
            if let Some(m) = v.to_ipv4_mapped() {
                return non_public(IpAddr::V4(m));
            }
            let s = v.segments();
            if v.is_loopback() {
                Some("a loopback address")
            } else if v.is_unspecified() || v.is_multicast() {
                Some("not a unicast address")
            } else if (s[0] & 0xfe00) == 0xfc00 {
                Some("a private address")
            } else if (s[0] & 0xffc0) == 0xfe80 {
                Some("a link-local address")
            } else if s[0] == 0x2001 && s[1] == 0x0db8 {
                Some("a reserved address")
            } else {
                None
            }
        }
    }
}

impl FetchPolicy {
    fn host_allowed(&self, host: &str) -> Option<bool> {
        // Some(explicit): allowed, and whether by an explicit IP literal.
        let host = host.trim_start_matches('[').trim_end_matches(']');
        for a in &self.allow {
            if a == "*" {
                return Some(false);
            }
            if let Some(suffix) = a.strip_prefix("*.") {
                if host.ends_with(&format!(".{suffix}")) {
                    return Some(false);
                }
            } else if a.eq_ignore_ascii_case(host) {
                return Some(host.parse::<IpAddr>().is_ok());
            }
        }
        None
    }

    /// The checked address to connect to for `url`.
    async fn check(&self, url: &reqwest::Url) -> Result<SocketAddr, ServiceError> {
        if !matches!(url.scheme(), "http" | "https") {
            return Err(refused(format!(
                "{url}: only http and https URLs are fetched"
            )));
        }
        let host = url
            .host_str()
            .ok_or_else(|| refused(format!("{url}: no host")))?
            .to_string();
        if self.allow.is_empty() {
            return Err(refused(format!(
                "{url}: fetching URLs is not enabled on this server (--allow-fetch)"
            )));
        }
        let explicit = self
            .host_allowed(&host)
            .ok_or_else(|| refused(format!("{url}: host {host} is not in --allow-fetch")))?;
        let port = url.port_or_known_default().unwrap_or(80);
        let bare = host
            .trim_start_matches('[')
            .trim_end_matches(']')
            .to_string();
        let addrs: Vec<SocketAddr> = tokio::net::lookup_host((bare.as_str(), port))
            .await
            .map_err(|e| refused(format!("{url}: cannot resolve {host}: {e}")))?
            .collect();
        let first = *addrs
            .first()
            .ok_or_else(|| refused(format!("{url}: {host} has no address")))?;
        if !explicit {
            for a in &addrs {
                if let Some(why) = non_public(a.ip()) {
                    return Err(refused(format!(
                        "{url}: {host} resolves to {}, {why}; only public addresses are fetched (list the address in --allow-fetch to allow it)",
                        a.ip()
                    )));
                }
            }
        }
        Ok(first)
    }

    /// A client that connects `host` to `addr` only (the checked address).
    fn client(&self, host: &str, addr: SocketAddr) -> Result<reqwest::Client, ServiceError> {
        reqwest::Client::builder()
            .redirect(reqwest::redirect::Policy::none())
            .timeout(self.timeout)
            .resolve(host, addr)
            .build()
            .map_err(|e| ServiceError::internal(format!("HTTP client: {e}")))
    }

    /// GET `url` (following checked redirects), at most `max_bytes`.
    pub async fn get(&self, url: &str) -> Result<Vec<u8>, ServiceError> {
        let _slot = match &self.slots {
            Some(s) => Some(
                s.clone()
                    .acquire_owned()
                    .await
                    .map_err(|_| ServiceError::internal("the fetch slots are closed"))?,
            ),
            None => None,
        };
        let mut url = reqwest::Url::parse(url).map_err(|e| refused(format!("{url}: {e}")))?;
        for _ in 0..=MAX_REDIRECTS {
            let addr = self.check(&url).await?;
            let host = url.host_str().unwrap_or_default().to_string();
            let r = self
                .client(&host, addr)?
                .get(url.clone())
                .send()
                .await
                .map_err(|e| refused(format!("{url}: {e}")))?;
            if r.status().is_redirection() {
                let next = r
                    .headers()
                    .get(reqwest::header::LOCATION)
                    .and_then(|v| v.to_str().ok())
                    .and_then(|l| url.join(l).ok())
                    .ok_or_else(|| refused(format!("{url}: redirect without a usable Location")))?;
                url = next;
                continue;
            }
            if !r.status().is_success() {
                return Err(refused(format!("{url}: answered {}", r.status())));
            }
            if r.content_length()
                .is_some_and(|n| n as usize > self.max_bytes)
            {
                return Err(ServiceError::FetchTooLarge(format!(
                    "{url}: larger than {} bytes",
                    self.max_bytes
                )));
            }
            return self.spool_body(&url, r).await;
        }
        Err(refused(format!(
            "{url}: more than {MAX_REDIRECTS} redirects"
        )))
    }

    /// The body of `r`, written to a spool file as it arrives and read back once whole
    /// (an endless or oversized body never sits in memory).
    async fn spool_body(
        &self,
        url: &reqwest::Url,
        mut r: reqwest::Response,
    ) -> Result<Vec<u8>, ServiceError> {
        let io = |e: std::io::Error| ServiceError::internal(format!("spooling {url}: {e}"));
        let dir = self.spool.clone().unwrap_or_else(std::env::temp_dir);
        let file = tokio::task::spawn_blocking(move || {
            std::fs::create_dir_all(&dir)?;
            tempfile::tempfile_in(&dir)
        })
        .await
        .map_err(|e| ServiceError::internal(format!("spool task: {e}")))?
        .map_err(io)?;
        let mut file = tokio::fs::File::from_std(file);
        let mut len = 0usize;
        while let Some(chunk) = r
            .chunk()
            .await
            .map_err(|e| refused(format!("{url}: {e}")))?
        {
            len += chunk.len();
            if len > self.max_bytes {
                return Err(ServiceError::FetchTooLarge(format!(
                    "{url}: larger than {} bytes",
                    self.max_bytes
                )));
            }
            file.write_all(&chunk).await.map_err(io)?;
        }
        file.flush().await.map_err(io)?;
        file.rewind().await.map_err(io)?;
        let mut body = Vec::with_capacity(len);
        file.read_to_end(&mut body).await.map_err(io)?;
        Ok(body)
    }

    /// POST `body` to `url` with extra headers (no redirects followed); the status.
    pub async fn post(
        &self,
        url: &str,
        body: Vec<u8>,
        headers: &[(&str, String)],
    ) -> Result<u16, ServiceError> {
        let url = reqwest::Url::parse(url).map_err(|e| refused(format!("{url}: {e}")))?;
        let addr = self.check(&url).await?;
        let host = url.host_str().unwrap_or_default().to_string();
        let mut req = self
            .client(&host, addr)?
            .post(url.clone())
            .header(reqwest::header::CONTENT_TYPE, "application/json")
            .body(body);
        for (k, v) in headers {
            req = req.header(*k, v);
        }
        let r = req
            .send()
            .await
            .map_err(|e| refused(format!("{url}: {e}")))?;
        Ok(r.status().as_u16())
    }

    /// Checks a URL without fetching it (for a callback given with a job).
    pub async fn allowed(&self, url: &str) -> Result<(), ServiceError> {
        let u = reqwest::Url::parse(url).map_err(|e| refused(format!("{url}: {e}")))?;
        self.check(&u).await.map(|_| ())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn private_loopback_and_link_local_addresses_are_not_public() {
        for a in [
            "127.0.0.1",
            "10.1.2.3",
            "192.168.0.9",
            "172.16.5.4",
            "169.254.169.254",
            "100.64.0.1",
            "0.0.0.0",
            "::1",
            "fe80::1",
            "fd00::5",
            "::ffff:10.0.0.1",
        ] {
            assert!(non_public(a.parse().unwrap()).is_some(), "{a}");
        }
        for a in ["93.184.216.34", "8.8.8.8", "2606:4700::1111"] {
            assert!(non_public(a.parse().unwrap()).is_none(), "{a}");
        }
    }

    #[test]
    fn hosts_match_names_patterns_and_literals() {
        let p = FetchPolicy {
            allow: vec![
                "assets.example.com".into(),
                "*.cdn.example.net".into(),
                "127.0.0.1".into(),
            ],
            ..Default::default()
        };
        assert_eq!(p.host_allowed("assets.example.com"), Some(false));
        assert_eq!(p.host_allowed("a.cdn.example.net"), Some(false));
        assert_eq!(p.host_allowed("cdn.example.net.evil.com"), None);
        assert_eq!(p.host_allowed("127.0.0.1"), Some(true));
        assert_eq!(p.host_allowed("localhost"), None);
    }
}
