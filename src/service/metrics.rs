//! The service's metrics through `prometheus-client` (OpenMetrics text at `/metrics`):
//! request counts and latency histograms per route, frames served, extraction and
//! per-frame solve times, cache events. Gauges (sessions and jobs by state, cache bytes)
//! are set at scrape time.

use std::sync::atomic::AtomicU64;

use prometheus_client::encoding::EncodeLabelSet;
use prometheus_client::metrics::counter::Counter;
use prometheus_client::metrics::family::Family;
use prometheus_client::metrics::gauge::Gauge;
use prometheus_client::metrics::histogram::Histogram;
use prometheus_client::registry::Registry;

/// The content type of [`Metrics::render`]'s text.
pub const CONTENT_TYPE: &str = "application/openmetrics-text; version=1.0.0; charset=utf-8";

/// Upper bounds (seconds) of the latency buckets.
const BUCKETS: [f64; 14] = [
    0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1.0, 2.5, 5.0, 10.0, 30.0,
];

fn histogram() -> Histogram {
    Histogram::new(BUCKETS)
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RequestLabels {
    method: String,
    route: String,
    status: u16,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct RouteLabels {
    method: String,
    route: String,
}

#[derive(Clone, Debug, Hash, PartialEq, Eq, EncodeLabelSet)]
struct StateLabel {
    state: &'static str,
}

/// The service's metrics and the registry that renders them.
pub struct Metrics {
    registry: Registry,
    requests: Family<RequestLabels, Counter>,
    latency: Family<RouteLabels, Histogram, fn() -> Histogram>,
    pub frames_served: Counter<u64, AtomicU64>,
    extraction: Histogram,
    solve: Histogram,
    pub cache_rebuilds: Counter<u64, AtomicU64>,
    pub cache_evictions: Counter<u64, AtomicU64>,
    sessions: Family<StateLabel, Gauge>,
    jobs: Family<StateLabel, Gauge>,
    cache_bytes: Gauge,
    cache_sessions: Gauge,
}

impl Default for Metrics {
    fn default() -> Metrics {
        let m = Metrics {
            registry: Registry::with_prefix("shapeshift"),
            requests: Family::default(),
            latency: Family::new_with_constructor(histogram),
            frames_served: Counter::default(),
            extraction: histogram(),
            solve: histogram(),
            cache_rebuilds: Counter::default(),
            cache_evictions: Counter::default(),
            sessions: Family::default(),
            jobs: Family::default(),
            cache_bytes: Gauge::default(),
            cache_sessions: Gauge::default(),
        };
        m.registered()
    }
}

impl Metrics {
    /// Registers every metric (handles share their values with the registry). A
    /// counter's name gets `_total` from the encoder.
    fn registered(mut self) -> Metrics {
        let r = &mut self.registry;
        let help = "HTTP requests by method, route and status";
        r.register("requests", help, self.requests.clone());
        let help = "Time to the response head";
        r.register("request_duration_seconds", help, self.latency.clone());
        r.register("sessions", "Sessions by state", self.sessions.clone());
        r.register("jobs", "Jobs by state", self.jobs.clone());
        let help = "Bytes held by prepared sessions in memory";
        r.register("cache_bytes", help, self.cache_bytes.clone());
        let help = "Prepared sessions in memory";
        r.register("cache_sessions", help, self.cache_sessions.clone());
        let help = "Prepared sessions rebuilt from the store";
        r.register("cache_rebuilds", help, self.cache_rebuilds.clone());
        let help = "Prepared sessions evicted";
        r.register("cache_evictions", help, self.cache_evictions.clone());
        let help = "Frames sent (frames, blends, animations)";
        r.register("frames_served", help, self.frames_served.clone());
        let help = "Extraction time per session";
        r.register("extraction_seconds", help, self.extraction.clone());
        let help = "Interpolation and solve time per frame";
        r.register("frame_solve_seconds", help, self.solve.clone());
        self
    }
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
        let (method, route) = (method.to_string(), route);
        self.latency
            .get_or_create(&RouteLabels {
                method: method.clone(),
                route: route.clone(),
            })
            .observe(seconds);
        self.requests
            .get_or_create(&RequestLabels {
                method,
                route,
                status,
            })
            .inc();
    }

    pub fn extraction_seconds(&self, s: f64) {
        self.extraction.observe(s);
    }

    pub fn solve_seconds(&self, s: f64) {
        self.solve.observe(s);
    }

    /// The OpenMetrics text, with the scrape-time gauges set from what is given.
    pub fn render(
        &self,
        sessions_by_state: &[(&'static str, usize)],
        jobs_by_state: &[(&'static str, usize)],
        cache_bytes: usize,
        cached: usize,
    ) -> String {
        for (family, counts) in [
            (&self.sessions, sessions_by_state),
            (&self.jobs, jobs_by_state),
        ] {
            for &(state, n) in counts {
                family.get_or_create(&StateLabel { state }).set(n as i64);
            }
        }
        self.cache_bytes.set(cache_bytes as i64);
        self.cache_sessions.set(cached as i64);
        let mut out = String::new();
        prometheus_client::encoding::text::encode(&mut out, &self.registry)
            .expect("writing to a String cannot fail");
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_text_names_every_metric_with_its_labels() {
        let m = Metrics::default();
        m.request("GET", route_label("/v1/sessions"), 200, 0.002);
        m.frames_served.inc_by(3);
        m.extraction_seconds(1.5);
        let text = m.render(&[("ready", 2)], &[("done", 1)], 4096, 1);
        for line in [
            "shapeshift_requests_total{method=\"GET\",route=\"/v1/sessions\",status=\"200\"} 1",
            "shapeshift_request_duration_seconds_bucket{le=\"0.0025\",method=\"GET\",route=\"/v1/sessions\"} 1",
            "shapeshift_frames_served_total 3",
            "shapeshift_sessions{state=\"ready\"} 2",
            "shapeshift_jobs{state=\"done\"} 1",
            "shapeshift_cache_bytes 4096",
            "shapeshift_extraction_seconds_count 1",
            "# EOF",
        ] {
            assert!(text.lines().any(|l| l == line), "{line} not in\n{text}");
        }
    }
}
