"""A ``shapeshift serve`` process on 127.0.0.1 for the tests: the binary is
$SHAPESHIFT_BIN, else the release build of this checkout."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import threading
from collections.abc import Iterator
from dataclasses import dataclass
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from shapeshift_client import Client, Session

ROOT = Path(__file__).resolve().parents[3]
BIN = os.environ.get("SHAPESHIFT_BIN") or str(ROOT / "target/release/shapeshift")
SECRET = "callback-secret-for-tests"


@dataclass
class Server:
    base: str
    pid: int
    process: subprocess.Popen[str]
    dir: str

    def stop(self) -> None:
        self.process.terminate()
        self.process.wait(60)
        shutil.rmtree(self.dir, ignore_errors=True)


def start_server(*args: str) -> Server:
    d = tempfile.mkdtemp(prefix="shapeshift-py-")
    env = {**os.environ, "SHAPESHIFT_TOKEN": ""}
    p = subprocess.Popen(
        [BIN, "serve", "--addr", "127.0.0.1:0", "--no-demo", "--data-dir", f"{d}/data", *args],
        stdout=subprocess.PIPE,
        stderr=open(f"{d}/log", "w"),
        text=True,
        env=env,
    )
    assert p.stdout is not None
    line = p.stdout.readline()
    m = re.match(r"listening on (\S+)", line)
    if not m:
        p.kill()
        raise RuntimeError(f"the server did not start: {line!r}\n{Path(d, 'log').read_text()}")
    threading.Thread(target=p.stdout.read, daemon=True).start()  # keep its stdout drained
    return Server(m[1], p.pid, p, d)


def cpu_seconds(pid: int) -> float:
    """CPU seconds the process has used (utime + stime)."""
    stat = Path(f"/proc/{pid}/stat").read_text()
    fields = stat[stat.rindex(")") + 2 :].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@dataclass
class Callbacks:
    url: str
    received: list[tuple[bytes, str | None]]


@pytest.fixture(scope="session")
def callbacks() -> Iterator[Callbacks]:
    """A receiver for job callbacks."""
    received: list[tuple[bytes, str | None]] = []

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:
            body = self.rfile.read(int(self.headers["Content-Length"]))
            received.append((body, self.headers.get("X-Shapeshift-Signature")))
            self.send_response(204)
            self.end_headers()

        def log_message(self, *a: object) -> None:
            pass

    httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    threading.Thread(target=httpd.serve_forever, daemon=True).start()
    yield Callbacks(f"http://127.0.0.1:{httpd.server_address[1]}/done", received)
    httpd.shutdown()


@pytest.fixture(scope="session")
def server() -> Iterator[Server]:
    # Two long streams at once are over the client budget: one must be released before
    # the next is taken (the abort test).
    s = start_server("--callback-secret", SECRET, "--allow-fetch", "127.0.0.1", "--max-client-work", "100")
    yield s
    s.stop()


@pytest.fixture(scope="session")
def poses() -> list[Path]:
    """The synthetic biped's three poses (glb), written by ``shapeshift demo``."""
    d = Path(tempfile.mkdtemp(prefix="shapeshift-poses-"))
    subprocess.run([BIN, "demo", "--out-dir", str(d)], check=True, stdout=subprocess.DEVNULL)
    return [d / f"pose-{i}.glb" for i in range(3)]


@pytest.fixture(scope="session")
def client(server: Server) -> Client:
    return Client(server.base)


@pytest.fixture(scope="session")
def session(client: Client, poses: list[Path]) -> Session:
    seen: list[str] = []
    s = client.upload(poses, method="mms", progress=lambda s: seen.append(s["status"]))
    assert s["status"] == "ready" and seen[-1] == "ready"
    return s
