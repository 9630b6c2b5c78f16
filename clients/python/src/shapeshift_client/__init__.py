"""shapeshift's Python client: ``Client(url, token)`` uploads poses, streams frames and
blends as numpy arrays, fetches animations and rigs, and runs render-farm jobs."""

from ._client import Client, Input, ShapeshiftError, verify_callback
from ._frames import Frame, parse_f32, write_f32
from ._types import Job, JobCallback, JobProgress, Progress, Session, SessionStats

__all__ = [
    "Client",
    "Frame",
    "Input",
    "Job",
    "JobCallback",
    "JobProgress",
    "Progress",
    "Session",
    "SessionStats",
    "ShapeshiftError",
    "parse_f32",
    "verify_callback",
    "write_f32",
]
