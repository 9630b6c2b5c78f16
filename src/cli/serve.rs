//! `shapeshift serve`: its flags read into a `ServeConfig` (`service::flags`), logging,
//! the runtime; and `shapeshift healthcheck`.

use std::net::SocketAddr;
use std::time::Duration;

use anyhow::{bail, Result};
use shapeshift::service::flags::ServeArgs;
use shapeshift::service::serve;

/// `shapeshift healthcheck`: GET /healthz on `addr` with a plain TCP request (the
/// container image has no HTTP client); success when it answers 200.
pub fn healthcheck(addr: &str) -> Result<()> {
    use std::io::{Read, Write};
    let target: SocketAddr = addr
        .parse()
        .map_err(|e| anyhow::anyhow!("--addr {addr}: {e}"))?;
    let timeout = Duration::from_secs(3);
    let mut tcp = std::net::TcpStream::connect_timeout(&target, timeout)?;
    tcp.set_read_timeout(Some(timeout))?;
    write!(
        tcp,
        "GET /healthz HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )?;
    let mut head = [0u8; 12];
    tcp.read_exact(&mut head)?;
    if &head[9..12] == b"200" {
        Ok(())
    } else {
        bail!(
            "{addr}: /healthz answered {}",
            String::from_utf8_lossy(&head)
        );
    }
}

/// `RUST_LOG` as target=level directives (`info`, `shapeshift=debug,tower_http=warn`);
/// info when unset or not understood. (tracing-subscriber's `Targets`: its `EnvFilter`
/// would add a regex engine to the build for span-field filters nobody here uses.)
fn log_filter() -> tracing_subscriber::filter::Targets {
    let default = || tracing_subscriber::filter::Targets::new().with_default(tracing::Level::INFO);
    match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => v.parse().unwrap_or_else(|e| {
            eprintln!("RUST_LOG={v}: {e}; logging at info");
            default()
        }),
        _ => default(),
    }
}

pub fn run(args: &ServeArgs) -> Result<()> {
    {
        use tracing_subscriber::layer::SubscriberExt;
        use tracing_subscriber::util::SubscriberInitExt;
        let logs = tracing_subscriber::fmt::layer()
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()));
        let _ = tracing_subscriber::registry()
            .with(logs)
            .with(log_filter())
            .try_init();
    }
    let config = args.config()?;
    Ok(shapeshift::service::runtime(args.async_workers)?.block_on(serve(config))?)
}
