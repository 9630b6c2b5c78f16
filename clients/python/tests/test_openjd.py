"""deploy/openjd/frames.yaml under ``openjd check`` and ``openjd run`` (PyPI openjd-cli)
against a real server: the chunked tasks' frame files, joined in order, are byte for
byte one request's frames."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT, Server
from shapeshift_client import Client, Session

TEMPLATE = ROOT / "deploy/openjd/frames.yaml"
OPENJD = shutil.which("openjd") or str(Path(sys.executable).with_name("openjd"))

if not Path(OPENJD).exists():
    if os.environ.get("SHAPESHIFT_REQUIRE_CLIENTS"):
        raise RuntimeError("SHAPESHIFT_REQUIRE_CLIENTS is set but openjd (pip install openjd-cli) is missing")
    pytest.skip("openjd-cli is not installed (pip install openjd-cli)", allow_module_level=True)


def openjd(*args: str) -> str:
    r = subprocess.run([OPENJD, *args], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, f"openjd {args[0]} failed:\n{r.stdout}\n{r.stderr}"
    return r.stdout


def test_the_template_passes_openjd_check() -> None:
    assert "passes validation" in openjd("check", str(TEMPLATE))


def run(server: Server, out: Path, **params: str) -> str:
    args = ["run", str(TEMPLATE), "--step", "Frames", "--run-dependencies"]
    base = {"ServerUrl": server.base, "OutputDir": str(out), "Python": sys.executable}
    for k, v in {**base, **params}.items():
        args += ["-p", f"{k}={v}"]
    return openjd(*args)


def test_chunked_f32_frames_of_uploaded_poses_equal_one_request(
    server: Server, client: Client, poses: list[Path], tmp_path: Path
) -> None:
    folder = tmp_path / "poses"
    folder.mkdir()
    for p in poses:
        shutil.copy(p, folder / p.name)
    log = run(server, tmp_path / "out", PosesDir=str(folder), From="0", To="2", LastFrame="49", ChunkSize="12", Refine="2")
    assert log.count("Frame(CHUNK[INT]) = ") >= 4, log  # the range came in chunks, not one task
    sid = (tmp_path / "out/session-id").read_text().strip()
    files = sorted((tmp_path / "out/frames").iterdir())
    assert [f.name for f in files] == [f"frame-{k:06d}.f32" for k in range(50)]
    joined = b"".join(f.read_bytes() for f in files)
    assert joined == client.frames_bytes(sid, 0, 2, count=50, refine=2)


@pytest.mark.parametrize("format", ["ndjson", "glb"])
def test_chunked_frames_of_a_session_equal_one_request(
    server: Server, client: Client, session: Session, tmp_path: Path, format: str
) -> None:
    run(server, tmp_path, SessionId=session["id"], From="1", To="2", LastFrame="16", ChunkSize="5", Format=format)
    assert (tmp_path / "session-id").read_text().strip() == session["id"]
    files = sorted((tmp_path / "frames").iterdir())
    assert len(files) == 17
    joined = b"".join(f.read_bytes() for f in files)
    assert joined == client.frames_bytes(session["id"], 1, 2, count=17, format=format)
