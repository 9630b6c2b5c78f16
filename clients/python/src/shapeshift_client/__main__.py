"""``shapeshift-client`` (or ``python -m shapeshift_client``): the commands a render
farm's job template runs.

    shapeshift-client --url URL upload POSE... [--option name=value] [--session-file F]
    shapeshift-client --url URL prepare --session-file F (--session ID | --poses-dir D)
    shapeshift-client --url URL frames (--session ID | --session-file F) --from 0 --to 1
        (--count 240 | --last-frame 239) [--frames 0-59] [--refine N] [--method M]
        [--format f32] --out-dir DIR

``frames --frames`` takes a chunk of the count's frame numbers ("12", "0-59",
"1,5-9"; as OpenJD's CHUNK[INT] gives them) and writes one file per frame,
``frame-000012.f32``, numbered as in the whole sequence: the files of every chunk,
joined in order, are the bytes of one request for all ``count`` frames.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence
from pathlib import Path

from ._client import Client, ShapeshiftError
from ._frames import Frame, write_f32


def frame_numbers(spec: str, count: int) -> list[int]:
    """The frame numbers of a range expression ("3", "0-9", "1,4-6"), each < count."""
    out: list[int] = []
    for part in spec.replace(" ", "").split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ValueError(f"--frames {spec!r}: {part!r} is not a frame number or a range a-b")
        lo, hi = int(m[1]), int(m[2] or m[1])
        if hi < lo or hi >= count:
            raise ValueError(f"--frames {spec!r}: {part!r} is outside 0-{count - 1}")
        out.extend(range(lo, hi + 1))
    return out


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _glbs(data: bytes) -> list[bytes]:
    """Back-to-back glbs, split by the length each header carries."""
    out, at = [], 0
    while at < len(data):
        n = int.from_bytes(data[at + 8 : at + 12], "little")
        if data[at : at + 4] != b"glTF" or n < 12 or at + n > len(data):
            raise ShapeshiftError(0, "bad_stream", f"glb frames: no glb at byte {at}")
        out.append(data[at : at + n])
        at += n
    return out


def _renumber_ndjson(line: bytes, k: int) -> bytes:
    fixed, n = re.subn(rb'^\{"index":\d+', b'{"index":%d' % k, line, count=1)
    if n != 1:
        raise ShapeshiftError(0, "bad_stream", "an ndjson frame does not start with its index")
    return fixed


def frames_command(client: Client, a: argparse.Namespace) -> None:
    session = a.session or Path(a.session_file).read_text().strip()
    numbers = frame_numbers(a.frames or f"0-{a.count - 1}", a.count)
    deltas = [k / (a.count - 1) if a.count > 1 else 0.0 for k in numbers]  # as the server spaces `count`
    out = Path(a.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    opts = dict(deltas=deltas, method=a.method, refine=a.refine)
    if a.format == "f32":
        for f in client.frames(session, a.from_, a.to, format="f32", **opts):
            k = numbers[f.index]
            _atomic_write(out / f"frame-{k:06d}.f32", write_f32(Frame(k, f.delta, f.positions)))
    else:
        body = client.frames_bytes(session, a.from_, a.to, format=a.format, **opts)
        pieces = _glbs(body) if a.format == "glb" else body.splitlines(keepends=True)
        if len(pieces) != len(numbers):
            raise ShapeshiftError(0, "bad_stream", f"{len(pieces)} frames came back for {len(numbers)} asked")
        for k, piece in zip(numbers, pieces):
            data = _renumber_ndjson(piece, k) if a.format == "ndjson" else piece
            _atomic_write(out / f"frame-{k:06d}.{a.format}", data)
    print(f"{len(numbers)} frames ({numbers[0]}-{numbers[-1]}) in {out}")


POSE_SUFFIXES = (".obj", ".glb", ".gltf", ".bin")


def prepare_command(client: Client, a: argparse.Namespace) -> None:
    """Reuses --session (once ready) or uploads the pose files of --poses-dir (in name
    order; a .gltf's .bin buffers beside it); the id goes to --session-file."""
    if a.session:
        s = client.wait_ready(a.session)
    elif a.poses_dir:
        files = sorted(p for p in Path(a.poses_dir).iterdir() if p.suffix.lower() in POSE_SUFFIXES)
        if not [p for p in files if p.suffix.lower() != ".bin"]:
            raise ValueError(f"{a.poses_dir}: no pose files (.obj, .glb, .gltf)")
        a.poses = [str(p) for p in files]
        return upload_command(client, a)
    else:
        raise ValueError("give --session or --poses-dir")
    _write_session(a.session_file, s["id"])
    print(s["id"])


def _write_session(path: str | None, id: str) -> None:
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        _atomic_write(Path(path), (id + "\n").encode())


def upload_command(client: Client, a: argparse.Namespace) -> None:
    options = {}
    for o in a.option:
        name, eq, value = o.partition("=")
        if not eq:
            raise ValueError(f"--option {o!r}: expected name=value")
        options[name] = value
    s = client.upload(
        a.poses,
        progress=lambda s: print(f"{s['status']}: {s['progress']['stage']} {s['progress']['fraction']:.0%}", file=sys.stderr),
        **options,
    )
    _write_session(a.session_file, s["id"])
    print(s["id"])


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="shapeshift-client", description=__doc__.split("\n\n")[0])
    p.add_argument("--url", default=os.environ.get("SHAPESHIFT_URL", "http://127.0.0.1:8080"))
    p.add_argument("--token", default=os.environ.get("SHAPESHIFT_TOKEN") or None)
    p.add_argument("--timeout", type=float, default=60.0, help="seconds for each blocking step")
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("upload", help="upload poses (one session), wait until ready, print its id")
    up.add_argument("poses", nargs="+")
    up.add_argument("--option", action="append", default=[], help="a session option, name=value")
    up.add_argument("--session-file", help="also write the session id here")

    pr = sub.add_parser("prepare", help="reuse a session or upload a folder of poses; write the id to a file")
    pr.add_argument("--session-file", required=True)
    pr.add_argument("--session", help="an existing session (empty: upload --poses-dir)")
    pr.add_argument("--poses-dir", help="pose files, uploaded in name order")
    pr.add_argument("--option", action="append", default=[], help="a session option, name=value")

    fr = sub.add_parser("frames", help="write frames of a count (or a chunk of them), one file each")
    who = fr.add_mutually_exclusive_group(required=True)
    who.add_argument("--session")
    who.add_argument("--session-file")
    fr.add_argument("--from", dest="from_", type=int, required=True)
    fr.add_argument("--to", type=int, required=True)
    n = fr.add_mutually_exclusive_group(required=True)
    n.add_argument("--count", type=int, help="frames of the whole sequence (δ = k/(count-1))")
    n.add_argument("--last-frame", type=int, help="the whole sequence is frames 0 to this (count - 1)")
    fr.add_argument("--frames", help="the chunk: frame numbers, e.g. 0-59 (default: all)")
    fr.add_argument("--method")
    fr.add_argument("--refine", type=int)
    fr.add_argument("--format", choices=["f32", "ndjson", "glb"], default="f32")
    fr.add_argument("--out-dir", required=True)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    a = parser().parse_args(argv)
    client = Client(a.url, a.token, timeout=a.timeout)
    try:
        if a.command == "frames":
            a.count = a.count if a.count is not None else a.last_frame + 1
            if a.count < 1:
                raise ValueError("--count must be at least 1 (--last-frame at least 0)")
        commands = {"frames": frames_command, "prepare": prepare_command, "upload": upload_command}
        commands[a.command](client, a)
    except (ShapeshiftError, ValueError, OSError) as e:
        print(f"shapeshift-client {a.command}: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
