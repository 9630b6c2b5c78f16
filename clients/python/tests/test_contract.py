"""The client held to api/openapi.yaml: the answers' TypedDicts have the schemas'
fields, and every query parameter and JSON body field the client sends is one the
contract declares for that route. (No server needed.)"""

from __future__ import annotations

import json
import urllib.parse
from pathlib import Path
from typing import Any, get_type_hints

import pytest
import yaml

import shapeshift_client as sc
from shapeshift_client import _client

CONTRACT = yaml.safe_load((Path(__file__).resolve().parents[3] / "api/openapi.yaml").read_text())
SCHEMAS = CONTRACT["components"]["schemas"]
SID = "0123456789abcdef0123456789abcdef"


@pytest.mark.parametrize(
    "typed, schema",
    [
        (sc.Session, SCHEMAS["Session"]),
        (sc.Progress, SCHEMAS["Session"]["properties"]["progress"]),
        (sc.SessionStats, SCHEMAS["Session"]["properties"]["stats"]),
        (sc.Job, SCHEMAS["Job"]),
        (sc.JobProgress, SCHEMAS["Job"]["properties"]["progress"]),
        (sc.JobCallback, SCHEMAS["Job"]["properties"]["callback"]),
    ],
    ids=lambda v: getattr(v, "__name__", ""),
)
def test_answer_types_have_the_schemas_fields(typed: Any, schema: dict[str, Any]) -> None:
    assert set(get_type_hints(typed)) == set(schema["properties"]), typed.__name__
    assert set(typed.__required_keys__) == set(schema["required"]), typed.__name__


class Sent(Exception):
    pass


def sent(call: Any) -> tuple[str, str, dict[str, list[str]], Any]:
    """What the client would send for ``call(client)``: method, route, query, body."""
    seen: list[tuple[str, str, Any]] = []

    def capture(self: Any, method: str, path: str, body: Any = None, **kw: Any) -> Any:
        seen.append((method, path, body))
        raise Sent()

    c = sc.Client("http://127.0.0.1:9")
    original = _client.Client._request
    _client.Client._request = capture  # type: ignore[method-assign]
    try:
        with pytest.raises(Sent):
            r = call(c)
            next(r) if hasattr(r, "__next__") else None
    finally:
        _client.Client._request = original  # type: ignore[method-assign]
    method, path, body = seen[0]
    url = urllib.parse.urlsplit(path)
    route = "/" + url.path.replace(SID, "{id}")
    data = json.loads(body.data) if body is not None and body.headers.get("Content-Type") == "application/json" else None
    return method, route, urllib.parse.parse_qs(url.query), data


def declared(method: str, route: str) -> tuple[set[str], set[str]]:
    """The query parameters and JSON body properties the contract declares."""
    op = CONTRACT["paths"][route][method.lower()]
    params = {p["name"] for p in op.get("parameters", []) if "$ref" not in p and p["in"] == "query"}
    schema = op.get("requestBody", {}).get("content", {}).get("application/json", {}).get("schema", {})
    return params, set(schema.get("properties", {}))


CALLS = {
    "frames": lambda c: c.frames(SID, 0, 1, count=3, method="mms", refine=2, format="ndjson"),
    "frames deltas": lambda c: c.frames_bytes(SID, 0, 1, deltas=[0.5], format="glb"),
    "blend": lambda c: c.blend(SID, [0.5, 0.5], method="linear", refine=1, format="f32"),
    "animation": lambda c: c.animation(SID, [0, 1], 10, method="mms", refine=1, fps=30),
    "rig": lambda c: c.rig(SID, [0, 1], 10, fps=30),
    "job": lambda c: c.submit_job([{"type": "frames", "from": 0, "to": 1, "count": 2}], session=SID, callback="http://x/"),
    "session": lambda c: c.session(SID),
}


@pytest.mark.parametrize("name", CALLS)
def test_what_the_client_sends_is_declared(name: str) -> None:
    method, route, query, body = sent(CALLS[name])
    assert route in CONTRACT["paths"], route
    params, fields = declared(method, route)
    assert set(query) <= params, f"{name}: {set(query) - params} not in the contract's {route} parameters"
    if body is not None:
        assert set(body) <= fields, f"{name}: {set(body) - fields} not in the contract's {route} body"
