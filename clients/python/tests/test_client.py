"""The client against a real ``shapeshift serve`` (conftest.py): upload → ready, frames
byte-equal to the server's own f32, an abandoned stream frees the server's solver,
blends, animation and rig, a job round trip with its signed callback, and every error
path as one ShapeshiftError."""

from __future__ import annotations

import json
import re
import struct
import time
import urllib.request
from collections.abc import Generator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from conftest import SECRET, Callbacks, Server, cpu_seconds, start_server
from shapeshift_client import Client, Frame, Session, ShapeshiftError, parse_f32, verify_callback, write_f32

UNKNOWN = "0123456789abcdef0123456789abcdef"


def raw(server: Server, path: str, body: Any = None) -> bytes:
    """The server's own bytes for a path, through plain urllib."""
    data = None if body is None else json.dumps(body).encode()
    req = urllib.request.Request(server.base + "/" + path, data=data, headers={"Content-Type": "application/json"})
    with urllib.request.urlopen(req) as r:
        return bytes(r.read())


def f32_of(frames: list[Frame]) -> bytes:
    return b"".join(write_f32(f) for f in frames)


# ---- sessions ----


def test_upload_of_paths_is_ready_with_parts_and_listed(client: Client, session: Session) -> None:
    assert session["stats"]["poses"] == 3
    assert (session["stats"]["components"] or 0) > 1
    assert any(s["id"] == session["id"] for s in client.sessions())
    assert len(client.mesh(session["id"])["poses"]) == 3
    assert client.components(session["id"])["components"] == session["stats"]["components"]


def test_bytes_and_named_bytes_upload_the_same_poses(client: Client, session: Session, poses: list[Path]) -> None:
    data = [p.read_bytes() for p in poses]
    a = client.upload(data)
    b = client.upload([data[0], ("second.glb", data[1]), data[2]], wait=False)
    assert b["status"] in ("queued", "extracting", "ready")
    b = client.wait_ready(b["id"])
    assert a["inputs"] == ["pose-0.glb", "pose-1.glb", "pose-2.glb"]
    assert b["inputs"] == ["pose-0.glb", "second.glb", "pose-2.glb"]
    assert a["stats"]["components"] == session["stats"]["components"]
    client.delete_session(a["id"])
    client.delete_session(b["id"])
    with pytest.raises(ShapeshiftError) as e:
        client.session(a["id"])
    assert e.value.status == 404


# ---- frames ----


def test_f32_and_ndjson_frames_equal_the_servers_bytes(client: Client, server: Server, session: Session) -> None:
    sid = session["id"]
    frames = list(client.frames(sid, 0, 2, count=9, refine=2))
    assert [f.index for f in frames] == list(range(9))
    assert frames[4].delta == 0.5
    assert frames[0].positions.shape == (session["stats"]["uploaded_vertices"], 3)
    assert frames[0].positions.dtype == np.float32
    own = raw(server, f"v1/sessions/{sid}/frames?from=0&to=2&count=9&refine=2&format=f32")
    assert f32_of(frames) == own
    assert f32_of(list(client.frames(sid, 0, 2, count=9, refine=2, format="ndjson"))) == own
    assert client.frames_bytes(sid, 0, 2, count=9, refine=2) == own
    assert f32_of(parse_f32(own)) == own


def test_deltas_as_a_list_and_glb_frames(client: Client, session: Session) -> None:
    frames = list(client.frames(session["id"], 1, 2, deltas=[0, 0.25, 1.5]))
    assert [f.delta for f in frames] == [0, 0.25, 1.5]
    glbs = client.frames_bytes(session["id"], 1, 2, deltas=[0, 0.25], format="glb")
    first = struct.unpack_from("<I", glbs, 8)[0]
    assert glbs[:4] == b"glTF" and glbs[first : first + 4] == b"glTF"


def test_frames_are_yielded_as_they_arrive(client: Client, session: Session) -> None:
    t0 = time.monotonic()
    first = None
    n = 0
    for f in client.frames(session["id"], 0, 1, count=3000):
        first = first if first is not None else time.monotonic() - t0
        n += 1
    total = time.monotonic() - t0
    assert n == 3000
    assert first is not None and first < total / 4, f"first frame after {first:.2f} s of {total:.2f} s"


def test_a_stream_left_or_closed_frees_the_servers_solver(client: Client, server: Server, session: Session) -> None:
    # 9,000 frames of the biped's 8,564 vertices are 77 M vertex-solves (~30 s of one
    # core), booked against the client: the server lets it have 100 M at once, so one
    # such stream runs, and the next is taken only once the one before is released.
    def taken() -> Generator[Frame, None, None]:
        t0 = time.monotonic()
        while True:
            frames = client.frames(session["id"], 0, 1, count=9000)
            try:
                assert next(frames).index == 0
                return frames
            except ShapeshiftError as e:
                if e.status != 429 or time.monotonic() - t0 > 2:
                    raise
                time.sleep(0.05)

    def idle_cpu() -> float:
        time.sleep(0.3)
        c0 = cpu_seconds(server.pid)
        time.sleep(1)
        return cpu_seconds(server.pid) - c0

    first = taken()
    next(first)
    first.close()  # as `del`, or a `with contextlib.closing(...)` block, does
    cpu = idle_cpu()
    assert cpu < 0.3, f"the server used {cpu:.2f} s of CPU in the second after the close"

    for f in taken():
        if f.index == 2:
            break
    cpu = idle_cpu()  # the generator left behind is collected, and closes its request
    assert cpu < 0.3, f"the server used {cpu:.2f} s of CPU in the second after the loop was left"
    taken().close()


def test_keyframes_stream_through_the_keys_each_key_once(client: Client, session: Session) -> None:
    frames = list(client.keyframes(session["id"], [0, 1, 2, 0], 5, refine=1))
    assert [f.index for f in frames] == list(range(13))
    pieces: list[Frame] = []
    for i, (a, b) in enumerate([(0, 1), (1, 2), (2, 0)]):
        part = list(client.frames(session["id"], a, b, count=5, refine=1))
        pieces += part[1:] if i else part
    assert all(np.array_equal(f.positions, p.positions) and f.delta == p.delta for f, p in zip(frames, pieces))


def test_a_blend_of_one_vector_and_of_a_list(client: Client, server: Server, session: Session) -> None:
    sid = session["id"]
    one = list(client.blend(sid, [0.2, 0.3, 0.5]))
    assert len(one) == 1 and one[0].delta == 0
    assert f32_of(one) == raw(server, f"v1/sessions/{sid}/blend", {"weights": [0.2, 0.3, 0.5], "format": "f32"})
    listed = list(client.blend(sid, np.eye(3), method="linear", format="ndjson"))
    assert [f.index for f in listed] == [0, 1, 2]
    pose1 = next(client.frames(sid, 0, 1, deltas=[1], method="linear"))
    assert np.array_equal(listed[1].positions, pose1.positions)


def test_an_animation_and_a_rig_are_glbs(client: Client, session: Session) -> None:
    anim = client.animation(session["id"], [0, 1, 2, 0], 13)
    rig = client.rig(session["id"], [0, 1, 2], 9)
    for glb in (anim, rig):
        assert glb[:4] == b"glTF" and struct.unpack_from("<I", glb, 8)[0] == len(glb)
    doc = json.loads(rig[20 : 20 + struct.unpack_from("<I", rig, 12)[0]])
    assert len(doc["skins"][0]["joints"]) == session["stats"]["components"]


# ---- jobs ----


def test_a_job_round_trip_with_a_signed_callback(
    client: Client, session: Session, callbacks: Callbacks, tmp_path: Path
) -> None:
    sid = session["id"]
    job = client.submit_job(
        [{"type": "frames", "from": 0, "to": 2, "count": 12}, {"type": "animation", "keys": [0, 1, 0], "frames": 8}],
        session=sid,
        callback=callbacks.url,
    )
    seen: list[int] = []
    done = client.wait_job(job["id"], progress=lambda j: seen.append(j["progress"]["frames_done"]))
    assert done["status"] == "done" and seen[-1] == done["progress"]["frames_total"]
    files = client.job_result(job["id"], tmp_path / "result")
    assert [f.name for f in files] == ["manifest.json", "000-frames.f32", "001-animation.glb"]
    assert files[1].read_bytes() == client.frames_bytes(sid, 0, 2, count=12)
    json.loads(files[0].read_text())

    for _ in range(100):
        if callbacks.received:
            break
        time.sleep(0.1)
    assert len(callbacks.received) == 1, "the callback arrived"
    body, signature = callbacks.received[0]
    assert json.loads(body)["job"] == job["id"]
    assert verify_callback(body, signature, SECRET)
    assert verify_callback(body.decode(), signature, SECRET.encode())
    assert not verify_callback(body, signature, "another secret")
    assert not verify_callback(body.replace(b'"done"', b'"failed"'), signature, SECRET)
    assert not verify_callback(body, None, SECRET)
    client.delete_job(job["id"])
    with pytest.raises(ShapeshiftError) as e:
        client.job(job["id"])
    assert (e.value.status, e.value.code) == (404, "not_found")


def test_a_job_that_brings_its_poses(client: Client, poses: list[Path], tmp_path: Path) -> None:
    job = client.submit_job(
        [{"type": "frames", "from": 0, "to": 1, "count": 3, "format": "ndjson"}], poses=poses, options={"reference": 1}
    )
    client.wait_job(job["id"])
    files = client.job_result(job["id"], tmp_path)
    assert files[1].name == "000-frames.ndjson"
    assert len(files[1].read_text().strip().split("\n")) == 3
    assert [j["id"] for j in client.jobs()].count(job["id"]) == 1


# ---- errors ----


def fails(status: int, code: str, pattern: str | None = None) -> Any:
    """Checks the ShapeshiftError a ``with`` block raises."""

    class Check:
        def __enter__(self) -> None:
            pass

        def __exit__(self, kind: Any, e: Any, tb: Any) -> bool:
            assert isinstance(e, ShapeshiftError), f"not a ShapeshiftError: {e!r}"
            assert (e.status, e.code) == (status, code), str(e)
            if pattern:
                assert re.search(pattern, e.message), e.message
            if status:
                assert e.request_id and re.fullmatch(r"[0-9a-f]{32}", e.request_id)
            else:
                assert e.request_id is None
            return True

    return Check()


def test_unknown_session_bad_id_bad_query(client: Client, session: Session) -> None:
    sid = session["id"]
    with fails(404, "not_found"):
        client.session(UNKNOWN)
    with fails(400, "bad_id"):
        client.session("nope")
    with fails(400, "bad_request", r"9"):
        next(client.frames(sid, 0, 9, count=3))
    with fails(400, "bad_request", r"δ|delta"):
        next(client.frames(sid, 0, 1, deltas=[5]))
    with fails(400, "bad_request", r"weight"):
        list(client.blend(sid, [1, 0]))


def test_a_broken_upload_names_its_file(client: Client) -> None:
    with fails(422, "bad_input", r"broken\.obj"):
        client.upload([("broken.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 7\n")])
    with fails(0, "bad_input", r"/nonexistent/pose\.obj"):
        client.upload(["/nonexistent/pose.obj"])


def test_over_budget_is_413_and_a_job_past_the_poses_is_400(client: Client, session: Session) -> None:
    with fails(413, "too_large", r"max-request-work"):
        next(client.frames(session["id"], 0, 1, count=100000, refine=64))
    # Checked against the session's pose count at submission.
    with fails(400, "bad_request", r"to = 7"):
        client.submit_job([{"type": "frames", "from": 0, "to": 7, "count": 2}], session=session["id"])


def test_a_failed_extraction_is_session_failed_and_its_frames_409(poses: list[Path]) -> None:
    failing = start_server("--extract-timeout", "1ms")
    try:
        c = Client(failing.base)
        s = c.upload(poses, wait=False)
        with fails(0, "session_failed", r"extract-timeout"):
            c.wait_ready(s["id"])
        with fails(409, "not_ready"):
            next(c.frames(s["id"], 0, 1, count=2))
    finally:
        failing.stop()


def test_a_timeout_and_an_unreachable_server(server: Server, session: Session) -> None:
    with fails(0, "timeout"):
        Client(server.base, long_timeout=0.001).rig(session["id"], [0, 1, 2, 1, 0], 60)
    with fails(0, "network", r"could not be reached"):
        Client("http://127.0.0.1:9").sessions()


def test_a_token_401_and_on_unauthorized_once() -> None:
    guarded = start_server("--token", "sesame")
    try:
        with fails(401, "unauthorized"):
            Client(guarded.base).sessions()
        asked = []

        def ask() -> str:
            asked.append(1)
            return "sesame"

        c = Client(guarded.base, "wrong", on_unauthorized=ask)
        assert c.sessions() == []
        assert asked == [1] and c.token == "sesame"
        with fails(401, "unauthorized"):
            Client(guarded.base, "wrong", on_unauthorized=lambda: "still wrong").sessions()
    finally:
        guarded.stop()
