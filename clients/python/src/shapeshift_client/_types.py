"""The answers' shapes, as api/openapi.yaml's schemas have them (tests/test_contract.py
holds them to the contract, field for field)."""

from __future__ import annotations

from typing import Any, Literal, Optional, TypedDict


class Progress(TypedDict):
    stage: str
    fraction: float


class SessionStats(TypedDict):
    poses: int
    vertices: int
    triangles: int
    uploaded_vertices: int
    components: Optional[int]


class Session(TypedDict):
    id: str
    status: Literal["queued", "extracting", "ready", "failed"]
    error: Optional[str]
    progress: Progress
    stats: SessionStats
    timings_ms: dict[str, float]
    inputs: list[str]
    warnings: list[str]
    options: dict[str, dict[str, Any]]
    created_ms: int
    last_used_ms: int
    expires_ms: int
    requeued: int
    cached: bool
    memory_bytes: Optional[int]


class JobProgress(TypedDict):
    frames_done: int
    frames_total: int
    fraction: float


class JobCallback(TypedDict):
    url: str
    attempts: int
    status: Optional[int]


class Job(TypedDict):
    id: str
    session: str
    status: Literal["queued", "running", "done", "failed"]
    error: Optional[str]
    progress: JobProgress
    requests: int
    outputs: list[str]
    attempts: int
    runner: Optional[str]
    callback: Optional[JobCallback]
    created_ms: int
    started_ms: Optional[int]
    finished_ms: Optional[int]
    result: Optional[str]
