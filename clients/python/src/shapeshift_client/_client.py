"""The client: one method per route of api/openapi.yaml, over the standard library's
HTTP (no other dependency than numpy). Frames and blends are generators that read the
stream as it arrives; closing one (leaving its loop) closes the request."""

from __future__ import annotations

import hashlib
import hmac
import json
import os
import socket
import tarfile
import time
import urllib.error
import urllib.parse
import urllib.request
from contextlib import closing
from collections.abc import Callable, Generator, Mapping, Sequence
from http.client import HTTPResponse
from pathlib import Path
from typing import Any, Protocol, Union, cast

import numpy.typing as npt

from ._frames import Frame, read_f32, read_ndjson
from ._multipart import Multipart
from ._types import Job, Session

#: A pose file: a path, bytes (named by their kind: glb or OBJ) or (name, bytes).
Input = Union[str, "os.PathLike[str]", bytes, tuple[str, bytes]]
Progress = Callable[[Any], None]
#: One weight per pose, or a list of such vectors (numpy arrays too).
Weights = Union[Sequence[float], Sequence[Sequence[float]], "npt.NDArray[Any]"]


class ShapeshiftError(Exception):
    """A failed request: the service's JSON error ``code`` and ``message``, the HTTP
    ``status`` (0 when no answer came: ``network``, ``timeout``; or for a session or job
    that failed: ``session_failed``, ``job_failed``) and the ``request_id`` the
    server's log has."""

    def __init__(self, status: int, code: str, message: str, request_id: str | None = None):
        super().__init__(f"{status} {code}: {message}" if status else f"{code}: {message}")
        self.status = status
        self.code = code
        self.message = message
        self.request_id = request_id


class Client:
    """``Client("http://127.0.0.1:8080", token)``. ``timeout`` (seconds) bounds each
    blocking step (connecting, each read); ``long_timeout`` those of uploads, meshes,
    animations, rigs and job results, which take longer to answer; ``on_unauthorized``
    returns a new token after a 401, and the request is sent once more."""

    def __init__(
        self,
        url: str,
        token: str | None = None,
        *,
        timeout: float = 30.0,
        long_timeout: float = 300.0,
        on_unauthorized: Callable[[], str] | None = None,
    ):
        self.url = url if url.endswith("/") else url + "/"
        self.token = token
        self.timeout = timeout
        self.long_timeout = long_timeout
        self.on_unauthorized = on_unauthorized

    # ---- sessions ----

    def sessions(self) -> list[Session]:
        return cast(list[Session], self._json("GET", "v1/sessions")["sessions"])

    def session(self, id: str) -> Session:
        return cast(Session, self._json("GET", f"v1/sessions/{id}"))

    def delete_session(self, id: str) -> None:
        self._request("DELETE", f"v1/sessions/{id}").close()

    def upload(
        self,
        inputs: Input | Sequence[Input],
        *,
        wait: bool = True,
        progress: Callable[[Session], None] | None = None,
        wait_timeout: float = 3600.0,
        **options: str | int | float,
    ) -> Session:
        """One session of the poses (in order); ``options`` are the session options
        (reference, method, levels, anim_times, …). With ``wait`` (the default) the
        answer is the session once ready."""
        form = Multipart()
        _add_poses(form, inputs)
        for k, v in options.items():
            form.field(k, str(v))
        s = cast(Session, self._json("POST", "v1/sessions", form, timeout=self.long_timeout))
        return self.wait_ready(s["id"], progress, wait_timeout) if wait else s

    def wait_ready(
        self, id: str, progress: Callable[[Session], None] | None = None, wait_timeout: float = 3600.0
    ) -> Session:
        """Polls until the session is ready; a failed extraction is ``session_failed``."""
        s = cast(Session, self._poll(lambda: self.session(id), ("ready", "failed"), progress, wait_timeout))
        if s["status"] == "failed":
            raise ShapeshiftError(0, "session_failed", f"session {id} failed: {s['error']}")
        return s

    def mesh(self, id: str) -> dict[str, Any]:
        return cast(dict[str, Any], self._json("GET", f"v1/sessions/{id}/mesh", timeout=self.long_timeout))

    def components(self, id: str) -> dict[str, Any]:
        return cast(dict[str, Any], self._json("GET", f"v1/sessions/{id}/components"))

    # ---- frames ----

    def frames(
        self,
        id: str,
        from_: int,
        to: int,
        *,
        count: int | None = None,
        deltas: Sequence[float] | None = None,
        method: str | None = None,
        refine: int | None = None,
        format: str = "f32",
    ) -> Generator[Frame, None, None]:
        """In-betweens of poses ``from_`` → ``to``: ``(index, delta, positions[V, 3])``
        each as it arrives (format f32 or ndjson)."""
        path = f"v1/sessions/{id}/frames?" + _frames_query(from_, to, count, deltas, method, refine, format)
        return self._stream("GET", path, None, format)

    def keyframes(
        self,
        id: str,
        keys: Sequence[int],
        count: int,
        *,
        method: str | None = None,
        refine: int | None = None,
        format: str = "f32",
    ) -> Generator[Frame, None, None]:
        """A keyframe animation through the poses ``keys``, ``count`` frames a segment
        (both ends included), as it streams; a key shared by two segments comes once, and
        ``index`` runs over the whole animation (δ is the frame's within its segment)."""
        index = 0
        for i in range(len(keys) - 1):
            with closing(self.frames(id, keys[i], keys[i + 1], count=count, method=method, refine=refine, format=format)) as segment:
                for f in segment:
                    if i > 0 and f.index == 0:
                        continue
                    yield Frame(index, f.delta, f.positions)
                    index += 1

    def frames_bytes(
        self,
        id: str,
        from_: int,
        to: int,
        *,
        count: int | None = None,
        deltas: Sequence[float] | None = None,
        method: str | None = None,
        refine: int | None = None,
        format: str = "f32",
    ) -> bytes:
        """The frames as one body, in any format (glb: one per frame, back to back)."""
        path = f"v1/sessions/{id}/frames?" + _frames_query(from_, to, count, deltas, method, refine, format)
        return self._bytes("GET", path)

    def blend(
        self,
        id: str,
        weights: Weights,
        *,
        method: str | None = None,
        refine: int | None = None,
        format: str = "f32",
    ) -> Generator[Frame, None, None]:
        """Blends of the poses: one weight vector or a list (δ is 0), as ``frames``."""
        body = _without_none(weights=_plain(weights), method=method, refine=refine, format=format)
        return self._stream("POST", f"v1/sessions/{id}/blend", _JsonBody(body), format)

    def blend_bytes(
        self,
        id: str,
        weights: Weights,
        *,
        method: str | None = None,
        refine: int | None = None,
        format: str = "f32",
    ) -> bytes:
        body = _without_none(weights=_plain(weights), method=method, refine=refine, format=format)
        return self._bytes("POST", f"v1/sessions/{id}/blend", _JsonBody(body))

    def animation(
        self,
        id: str,
        keys: Sequence[int],
        frames: int,
        *,
        method: str | None = None,
        refine: int | None = None,
        fps: float | None = None,
    ) -> bytes:
        """A keyframe animation glb."""
        body = _without_none(keys=list(keys), frames=frames, method=method, refine=refine, fps=fps)
        return self._bytes("POST", f"v1/sessions/{id}/animation", _JsonBody(body), timeout=self.long_timeout)

    def rig(self, id: str, keys: Sequence[int], frames: int, *, fps: float | None = None) -> bytes:
        """The pose configuration as a skinned glb rig over ``keys``."""
        q = _without_none(keys=",".join(str(k) for k in keys), frames=frames, fps=fps)
        path = f"v1/sessions/{id}/rig?" + urllib.parse.urlencode(q)
        return self._bytes("GET", path, timeout=self.long_timeout)

    # ---- jobs ----

    def submit_job(
        self,
        requests: Sequence[Mapping[str, Any]],
        *,
        session: str | None = None,
        inputs: Mapping[str, Any] | None = None,
        poses: Input | Sequence[Input] | None = None,
        options: Mapping[str, str | int | float] | None = None,
        callback: str | None = None,
    ) -> Job:
        """A job over a ``session``, input URLs (``inputs``: {"urls", "options"}), or
        ``poses`` it brings (with session ``options``; sent as multipart)."""
        job = _without_none(requests=[dict(r) for r in requests], session=session, inputs=inputs, callback=callback)
        if poses is None:
            return cast(Job, self._json("POST", "v1/jobs", _JsonBody(job)))
        form = Multipart()
        _add_poses(form, poses)
        for k, v in (options or {}).items():
            form.field(k, str(v))
        form.field("job", json.dumps(job))
        return cast(Job, self._json("POST", "v1/jobs", form, timeout=self.long_timeout))

    def job(self, id: str) -> Job:
        return cast(Job, self._json("GET", f"v1/jobs/{id}"))

    def jobs(self) -> list[Job]:
        return cast(list[Job], self._json("GET", "v1/jobs")["jobs"])

    def delete_job(self, id: str) -> None:
        self._request("DELETE", f"v1/jobs/{id}").close()

    def wait_job(
        self, id: str, progress: Callable[[Job], None] | None = None, wait_timeout: float = 3600.0
    ) -> Job:
        """Polls until the job is done; a failed job is ``job_failed``."""
        j = cast(Job, self._poll(lambda: self.job(id), ("done", "failed"), progress, wait_timeout))
        if j["status"] == "failed":
            raise ShapeshiftError(0, "job_failed", f"job {id} failed: {j['error']}")
        return j

    def job_result(self, id: str, directory: str | os.PathLike[str]) -> list[Path]:
        """Extracts the result tar (read as it arrives) into ``directory``; the files
        written, in the tar's order (``manifest.json`` first)."""
        out = Path(directory)
        out.mkdir(parents=True, exist_ok=True)
        written = []
        with self._request("GET", f"v1/jobs/{id}/result", timeout=self.long_timeout) as r:
            try:
                with tarfile.open(fileobj=r, mode="r|") as tar:
                    for member in tar:
                        tar.extract(member, out, filter="data")
                        written.append(out / member.name)
            except (tarfile.TarError, OSError) as e:
                raise _broken(f"v1/jobs/{id}/result", e) from e
        return written

    # ---- requests ----

    def _json(self, method: str, path: str, body: _Body | None = None, *, timeout: float | None = None) -> Any:
        with self._request(method, path, body, timeout=timeout) as r:
            try:
                return json.loads(r.read())
            except (OSError, ValueError) as e:
                raise _broken(path, e) from e

    def _bytes(self, method: str, path: str, body: _Body | None = None, *, timeout: float | None = None) -> bytes:
        with self._request(method, path, body, timeout=timeout) as r:
            try:
                return r.read()
            except OSError as e:
                raise _broken(path, e) from e

    def _stream(self, method: str, path: str, body: _Body | None, format: str) -> Generator[Frame, None, None]:
        r = self._request(method, path, body)
        vertices = int(r.headers.get("X-Vertex-Count") or 0)
        try:
            frames = read_ndjson(r) if format == "ndjson" else read_f32(r)
            for f in frames:
                if vertices and f.positions.shape[0] != vertices:
                    raise ShapeshiftError(
                        0, "bad_stream", f"{path}: frame {f.index} has {f.positions.shape[0]} vertices, not {vertices}"
                    )
                yield f
        except (OSError, ValueError) as e:
            raise _broken(path, e) from e
        finally:
            r.close()  # a loop left early closes the connection: the server stops solving

    def _request(
        self, method: str, path: str, body: _Body | None = None, *, timeout: float | None = None
    ) -> HTTPResponse:
        url = urllib.parse.urljoin(self.url, path)
        for attempt in range(2):
            headers = dict(body.headers) if body else {}
            if self.token:
                headers["Authorization"] = f"Bearer {self.token}"
            req = urllib.request.Request(url, data=body.data if body else None, headers=headers, method=method)
            try:
                return cast(HTTPResponse, urllib.request.urlopen(req, timeout=timeout or self.timeout))
            except urllib.error.HTTPError as e:
                if e.code == 401 and attempt == 0 and self.on_unauthorized:
                    e.close()
                    self.token = self.on_unauthorized()
                    continue
                raise _error_of(e) from None
            except (TimeoutError, socket.timeout) as e:
                raise ShapeshiftError(0, "timeout", f"{url}: no answer within {timeout or self.timeout} s") from e
            except urllib.error.URLError as e:
                if isinstance(e.reason, (TimeoutError, socket.timeout)):
                    raise ShapeshiftError(0, "timeout", f"{url}: no answer within {timeout or self.timeout} s") from e
                raise ShapeshiftError(0, "network", f"{url}: the server could not be reached ({e.reason})") from e
            except OSError as e:
                raise ShapeshiftError(0, "network", f"{url}: the server could not be reached ({e})") from e
        raise AssertionError("unreachable")

    def _poll(
        self, get: Callable[[], Any], final: tuple[str, str], progress: Progress | None, wait_timeout: float
    ) -> Any:
        until = time.monotonic() + wait_timeout
        wait = 0.1
        while True:
            v = get()
            if progress:
                progress(v)
            if v["status"] in final:
                return v
            if time.monotonic() > until:
                raise ShapeshiftError(0, "timeout", f"still {v['status']} after {wait_timeout} s")
            time.sleep(wait)
            wait = min(wait * 2, 1.0)


def verify_callback(body: bytes | str, header: str | None, secret: str | bytes) -> bool:
    """Whether an ``X-Shapeshift-Signature`` header (``sha256=<hex>``) signs ``body``
    with ``secret`` (HMAC-SHA256, compared in constant time)."""
    if not header or not header.strip().startswith("sha256="):
        return False
    key = secret.encode() if isinstance(secret, str) else secret
    data = body.encode() if isinstance(body, str) else body
    expected = "sha256=" + hmac.new(key, data, hashlib.sha256).hexdigest()
    return hmac.compare_digest(expected, header.strip())


# ---- helpers ----


class _Body(Protocol):
    @property
    def data(self) -> bytes: ...

    @property
    def headers(self) -> Mapping[str, str]: ...


class _JsonBody:
    def __init__(self, value: Any):
        self.data = json.dumps(value).encode()
        self.headers = {"Content-Type": "application/json"}


def _add_poses(form: Multipart, inputs: Input | Sequence[Input]) -> None:
    many = isinstance(inputs, (list, tuple)) and not (
        isinstance(inputs, tuple) and len(inputs) == 2 and isinstance(inputs[0], str) and isinstance(inputs[1], bytes)
    )
    items = cast(Sequence[Input], inputs) if many else [cast(Input, inputs)]
    for i, item in enumerate(items):
        if isinstance(item, bytes):
            name, data = f"pose-{i}" + (".glb" if item[:4] == b"glTF" else ".obj"), item
        elif isinstance(item, tuple):
            name, data = item
        else:
            p = Path(item)
            try:
                data = p.read_bytes()
            except OSError as e:
                raise ShapeshiftError(0, "bad_input", f"{p}: cannot read ({e.strerror})") from e
            name = p.name
        form.file("buffer" if name.lower().endswith(".bin") else "pose", name, data)


def _frames_query(
    from_: int,
    to: int,
    count: int | None,
    deltas: Sequence[float] | None,
    method: str | None,
    refine: int | None,
    format: str,
) -> str:
    q = _without_none(
        **{"from": from_, "to": to},
        count=count,
        deltas=None if deltas is None else ",".join(repr(float(d)) for d in deltas),
        method=method,
        refine=refine,
        format=format,
    )
    return urllib.parse.urlencode(q)


def _without_none(**kv: Any) -> dict[str, Any]:
    return {k: v for k, v in kv.items() if v is not None}


def _plain(weights: Any) -> Any:
    """Weights as JSON lists (numpy arrays included)."""
    return weights.tolist() if hasattr(weights, "tolist") else [_plain(w) if not isinstance(w, (int, float)) else float(w) for w in weights]


def _error_of(e: urllib.error.HTTPError) -> ShapeshiftError:
    request_id = e.headers.get("X-Request-Id") if e.headers else None
    code, message = "http", e.reason or f"HTTP {e.code}"
    try:
        err = json.loads(e.read())["error"]
        code, message = err["code"], err["message"]
    except (OSError, ValueError, KeyError, TypeError):
        pass  # not the JSON error shape (a proxy in between): keep the status text
    finally:
        e.close()
    return ShapeshiftError(e.code, code, str(message), request_id)


def _broken(path: str, e: Exception) -> ShapeshiftError:
    if isinstance(e, ShapeshiftError):
        return e
    if isinstance(e, (TimeoutError, socket.timeout)):
        return ShapeshiftError(0, "timeout", f"{path}: the stream stalled")
    return ShapeshiftError(0, "bad_stream", f"{path}: the answer broke off ({e})")
