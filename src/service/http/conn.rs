//! Connections whose HTTP parse errors are answered in the JSON error shape.
//!
//! hyper answers a request it cannot parse (400), a request line over its limit (414)
//! and a head over its buffer or header count (431) itself, before any handler or
//! middleware sees it, with an empty body. A client then gets no `{"error": …}` to show.
//! This wrapper of the accepted socket recognises those bodiless answers as hyper writes
//! them (the service's own 4xx always carry a JSON body) and writes them with one.

use std::io;
use std::pin::Pin;
use std::task::{ready, Context, Poll};

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};

/// The listening socket; accepted connections are wrapped in [`JsonParseErrors`].
pub struct Listener {
    pub inner: TcpListener,
    /// Sent as `X-Shapeshift-Replica`, as on every other response.
    pub replica: String,
}

impl Listener {
    /// An accepted socket as the service runs it.
    pub fn wrap(&self, io: TcpStream) -> JsonParseErrors<TcpStream> {
        // Without it Nagle holds a frame's last partial segment until the client's
        // delayed ACK (up to 40 ms on Linux): most of a slider move's latency.
        if let Err(e) = io.set_nodelay(true) {
            tracing::debug!(error = %e, "TCP_NODELAY not set");
        }
        JsonParseErrors {
            inner: io,
            replica: self.replica.clone(),
            pending: Vec::new(),
            written: 0,
            replaced: 0,
        }
    }
}

impl<T> JsonParseErrors<T> {
    /// The socket underneath.
    pub fn get_ref(&self) -> &T {
        &self.inner
    }
}

pub struct JsonParseErrors<T> {
    inner: T,
    replica: String,
    /// A rewritten answer being written, and how much of it is out.
    pending: Vec<u8>,
    written: usize,
    /// Length of hyper's buffer the rewritten answer stands for.
    replaced: usize,
}

/// The JSON answer for one of hyper's bodiless parse-error heads, if `buf` is one.
fn rewrite(buf: &[u8], replica: &str) -> Option<Vec<u8>> {
    let head = std::str::from_utf8(buf).ok()?;
    let rest = head.strip_prefix("HTTP/1.1 ")?;
    if !head.ends_with("\r\n\r\n") {
        return None;
    }
    let (code, message) = match rest.get(..3)? {
        "400" => ("bad_request", "the request is not valid HTTP/1.1"),
        "414" => (
            "uri_too_long",
            "the request line (path and query) is longer than the server reads (64 KiB)",
        ),
        "431" => (
            "headers_too_large",
            "the request head has too many or too large header fields",
        ),
        _ => return None,
    };
    let mut lines = head.trim_end_matches("\r\n").split("\r\n");
    let status = lines.next()?;
    let others: Vec<&str> = lines.collect();
    if !others
        .iter()
        .any(|l| l.eq_ignore_ascii_case("content-length: 0"))
    {
        return None;
    }
    let body = serde_json::json!({"error": {"code": code, "message": message}}).to_string();
    let mut out = format!("{status}\r\n");
    for l in &others {
        if !l.to_ascii_lowercase().starts_with("content-length:") {
            out.push_str(l);
            out.push_str("\r\n");
        }
    }
    // hyper closes the connection after these; say so if it did not.
    if !others
        .iter()
        .any(|l| l.to_ascii_lowercase().starts_with("connection:"))
    {
        out.push_str("connection: close\r\n");
    }
    out.push_str(&format!(
        "content-type: application/json\r\ncontent-length: {}\r\n{}: {replica}\r\n\r\n{body}",
        body.len(),
        super::REPLICA_HEADER
    ));
    Some(out.into_bytes())
}

impl<T: AsyncWrite + Unpin> JsonParseErrors<T> {
    /// Writes the pending answer; `Ready` once all of it is out.
    fn drain(&mut self, cx: &mut Context<'_>) -> Poll<io::Result<usize>> {
        while self.written < self.pending.len() {
            let n =
                ready!(Pin::new(&mut self.inner).poll_write(cx, &self.pending[self.written..]))?;
            if n == 0 {
                return Poll::Ready(Err(io::ErrorKind::WriteZero.into()));
            }
            self.written += n;
        }
        self.pending.clear();
        self.written = 0;
        Poll::Ready(Ok(std::mem::take(&mut self.replaced)))
    }
}

impl<T: AsyncRead + Unpin> AsyncRead for JsonParseErrors<T> {
    fn poll_read(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<T: AsyncWrite + Unpin> AsyncWrite for JsonParseErrors<T> {
    fn poll_write(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        let this = &mut *self;
        if this.pending.is_empty() {
            // Only a short head can be one of hyper's automatic answers.
            match (buf.len() < 512)
                .then(|| rewrite(buf, &this.replica))
                .flatten()
            {
                Some(answer) => {
                    this.pending = answer;
                    this.replaced = buf.len();
                }
                None => return Pin::new(&mut this.inner).poll_write(cx, buf),
            }
        }
        this.drain(cx)
    }

    fn poll_write_vectored(
        mut self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        let mut non_empty = bufs.iter().filter(|b| !b.is_empty());
        match (non_empty.next(), non_empty.next()) {
            // One buffer: it may be a whole automatic answer.
            (Some(one), None) => {
                let one: &[u8] = one;
                self.poll_write(cx, one)
            }
            _ if self.pending.is_empty() => Pin::new(&mut self.inner).poll_write_vectored(cx, bufs),
            _ => self.drain(cx),
        }
    }

    fn is_write_vectored(&self) -> bool {
        self.inner.is_write_vectored()
    }

    fn poll_flush(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        if !self.pending.is_empty() {
            ready!(self.drain(cx))?;
        }
        Pin::new(&mut self.inner).poll_flush(cx)
    }

    fn poll_shutdown(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        if !self.pending.is_empty() {
            ready!(self.drain(cx))?;
        }
        Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

#[cfg(test)]
mod tests {
    use super::rewrite;

    #[tokio::test]
    async fn accepted_connections_send_without_waiting_for_acks() {
        let inner = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let addr = inner.local_addr().unwrap();
        let l = super::Listener {
            inner,
            replica: "r".into(),
        };
        let _client = tokio::net::TcpStream::connect(addr).await.unwrap();
        let (tcp, _) = l.inner.accept().await.unwrap();
        let io = l.wrap(tcp);
        assert!(io.inner.nodelay().unwrap(), "TCP_NODELAY is set");
    }

    #[test]
    fn hypers_bodiless_parse_errors_get_a_json_body_and_nothing_else_changes() {
        let head = b"HTTP/1.1 431 Request Header Fields Too Large\r\ncontent-length: 0\r\ndate: Mon, 14 Dec 2026 19:00:00 GMT\r\n\r\n";
        let out = String::from_utf8(rewrite(head, "r1").unwrap()).unwrap();
        let (h, body) = out.split_once("\r\n\r\n").unwrap();
        assert!(h.starts_with("HTTP/1.1 431 "), "{h}");
        assert!(h.contains("content-type: application/json"), "{h}");
        assert!(
            h.contains(&format!("content-length: {}", body.len())),
            "{h}"
        );
        assert!(h.contains("date: Mon"), "{h}");
        let v: serde_json::Value = serde_json::from_str(body).unwrap();
        assert_eq!(v["error"]["code"], "headers_too_large");
        // The service's own answers (a body, or another status) pass untouched.
        assert!(rewrite(
            b"HTTP/1.1 400 Bad Request\r\ncontent-length: 52\r\n\r\n",
            "r"
        )
        .is_none());
        assert!(rewrite(b"HTTP/1.1 204 No Content\r\ncontent-length: 0\r\n\r\n", "r").is_none());
        assert!(rewrite(b"HTTP/1.1 414 URI Too Long\r\ncontent-length: 0\r\n", "r").is_none());
    }
}
