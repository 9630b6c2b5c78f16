//! Prometheus text metrics, kept by hand: request counts and latency histograms per
//! route, frames served, extraction and per-frame solve times. Gauges (sessions by
//! state, cache bytes) are read at scrape time.

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};

use dashmap::DashMap;

/// Upper bounds (seconds) of the latency buckets.
const BUCKETS: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

#[derive(Default)]
struct Histogram {
    counts: [AtomicU64; BUCKETS.len()],
    count: AtomicU64,
    /// Sum in microseconds (atomic integers; rendered in seconds).
    sum_us: AtomicU64,
}

impl Histogram {
    fn observe(&self, seconds: f64) {
        for (b, c) in BUCKETS.iter().zip(&self.counts) {
            if seconds <= *b {
                c.fetch_add(1, Relaxed);
            }
        }
        self.count.fetch_add(1, Relaxed);
        self.sum_us.fetch_add((seconds * 1e6) as u64, Relaxed);
    }

    fn render(&self, out: &mut String, name: &str, labels: &str) {
        let sep = if labels.is_empty() { "" } else { "," };
        for (b, c) in BUCKETS.iter().zip(&self.counts) {
            let _ = writeln!(
                out,
                "{name}_bucket{{{labels}{sep}le=\"{b}\"}} {}",
                c.load(Relaxed)
            );
        }
        let n = self.count.load(Relaxed);
        let _ = writeln!(out, "{name}_bucket{{{labels}{sep}le=\"+Inf\"}} {n}");
        let lb = if labels.is_empty() {
            String::new()
        } else {
            format!("{{{labels}}}")
        };
        let _ = writeln!(
            out,
            "{name}_sum{lb} {}",
            self.sum_us.load(Relaxed) as f64 / 1e6
        );
        let _ = writeln!(out, "{name}_count{lb} {n}");
    }
}

/// The service's counters.
#[derive(Default)]
pub struct Metrics {
    requests: DashMap<(String, String, u16), AtomicU64>,
    latency: DashMap<(String, String), Histogram>,
    pub frames_served: AtomicU64,
    extraction: Histogram,
    solve: Histogram,
    pub extractions: AtomicU64,
    pub cache_rebuilds: AtomicU64,
    pub cache_evictions: AtomicU64,
}

/// A route label: the path with ids replaced by `{id}` (bounded label values).
pub fn route_label(path: &str) -> String {
    let known = [
        "/healthz",
        "/readyz",
        "/metrics",
        "/v1/openapi.yaml",
        "/v1/sessions",
        "/v1/sessions/{id}",
        "/v1/sessions/{id}/components",
        "/v1/sessions/{id}/frames",
        "/v1/sessions/{id}/blend",
        "/v1/sessions/{id}/animation",
        "/v1/jobs",
        "/v1/jobs/{id}",
        "/v1/jobs/{id}/result",
    ];
    let shaped: Vec<&str> = path
        .split('/')
        .map(|s| {
            if super::id::Id::parse(s).is_ok() {
                "{id}"
            } else {
                s
            }
        })
        .collect();
    let shaped = shaped.join("/");
    if known.contains(&shaped.as_str()) {
        shaped
    } else {
        "other".into()
    }
}

impl Metrics {
    pub fn request(&self, method: &str, route: String, status: u16, seconds: f64) {
        self.requests
            .entry((method.to_string(), route.clone(), status))
            .or_default()
            .fetch_add(1, Relaxed);
        self.latency
            .entry((method.to_string(), route))
            .or_default()
            .observe(seconds);
    }

    pub fn extraction_seconds(&self, s: f64) {
        self.extractions.fetch_add(1, Relaxed);
        self.extraction.observe(s);
    }

    pub fn solve_seconds(&self, s: f64) {
        self.solve.observe(s);
    }

    /// The Prometheus text, with the scrape-time gauges given.
    pub fn render(
        &self,
        sessions_by_state: &[(&str, usize)],
        jobs_by_state: &[(&str, usize)],
        cache_bytes: usize,
        cached: usize,
    ) -> String {
        let mut out = String::new();
        out.push_str("# HELP shapeshift_requests_total HTTP requests by method, route and status.\n# TYPE shapeshift_requests_total counter\n");
        let mut rows: Vec<_> = self
            .requests
            .iter()
            .map(|e| (e.key().clone(), e.value().load(Relaxed)))
            .collect();
        rows.sort();
        for ((m, r, s), n) in rows {
            let _ = writeln!(
                out,
                "shapeshift_requests_total{{method=\"{m}\",route=\"{r}\",status=\"{s}\"}} {n}"
            );
        }
        out.push_str("# HELP shapeshift_request_duration_seconds Time to the response head.\n# TYPE shapeshift_request_duration_seconds histogram\n");
        let mut keys: Vec<_> = self.latency.iter().map(|e| e.key().clone()).collect();
        keys.sort();
        for k in keys {
            if let Some(h) = self.latency.get(&k) {
                h.render(
                    &mut out,
                    "shapeshift_request_duration_seconds",
                    &format!("method=\"{}\",route=\"{}\"", k.0, k.1),
                );
            }
        }
        out.push_str(
            "# HELP shapeshift_sessions Sessions by state.\n# TYPE shapeshift_sessions gauge\n",
        );
        for (state, n) in sessions_by_state {
            let _ = writeln!(out, "shapeshift_sessions{{state=\"{state}\"}} {n}");
        }
        out.push_str("# HELP shapeshift_jobs Jobs by state.\n# TYPE shapeshift_jobs gauge\n");
        for (state, n) in jobs_by_state {
            let _ = writeln!(out, "shapeshift_jobs{{state=\"{state}\"}} {n}");
        }
        let _ = writeln!(out, "# HELP shapeshift_cache_bytes Bytes held by prepared sessions in memory.\n# TYPE shapeshift_cache_bytes gauge\nshapeshift_cache_bytes {cache_bytes}");
        let _ = writeln!(out, "# HELP shapeshift_cache_sessions Prepared sessions in memory.\n# TYPE shapeshift_cache_sessions gauge\nshapeshift_cache_sessions {cached}");
        let _ = writeln!(out, "# HELP shapeshift_cache_rebuilds_total Prepared sessions rebuilt from the store.\n# TYPE shapeshift_cache_rebuilds_total counter\nshapeshift_cache_rebuilds_total {}", self.cache_rebuilds.load(Relaxed));
        let _ = writeln!(out, "# HELP shapeshift_cache_evictions_total Prepared sessions evicted.\n# TYPE shapeshift_cache_evictions_total counter\nshapeshift_cache_evictions_total {}", self.cache_evictions.load(Relaxed));
        let _ = writeln!(out, "# HELP shapeshift_frames_served_total Frames sent (frames, blends, animations).\n# TYPE shapeshift_frames_served_total counter\nshapeshift_frames_served_total {}", self.frames_served.load(Relaxed));
        out.push_str("# HELP shapeshift_extraction_seconds Extraction time per session.\n# TYPE shapeshift_extraction_seconds histogram\n");
        self.extraction
            .render(&mut out, "shapeshift_extraction_seconds", "");
        out.push_str("# HELP shapeshift_frame_solve_seconds Interpolation + solve time per frame.\n# TYPE shapeshift_frame_solve_seconds histogram\n");
        self.solve
            .render(&mut out, "shapeshift_frame_solve_seconds", "");
        out
    }
}
