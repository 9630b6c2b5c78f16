"""multipart/form-data bodies (RFC 7578): file parts and fields, in order."""

from __future__ import annotations

import secrets
from collections.abc import Mapping


def _quoted(s: str) -> str:
    return s.replace("\\", "\\\\").replace('"', "%22").replace("\r", "%0D").replace("\n", "%0A")


class Multipart:
    def __init__(self) -> None:
        self.boundary = "shapeshift-" + secrets.token_hex(16)
        self._parts: list[bytes] = []

    def field(self, name: str, value: str) -> None:
        self._parts.append(self._head(f'form-data; name="{_quoted(name)}"') + value.encode() + b"\r\n")

    def file(self, name: str, filename: str, data: bytes) -> None:
        disposition = f'form-data; name="{_quoted(name)}"; filename="{_quoted(filename)}"'
        head = self._head(disposition, "Content-Type: application/octet-stream\r\n")
        self._parts.append(head + data + b"\r\n")

    def _head(self, disposition: str, extra: str = "") -> bytes:
        return f"--{self.boundary}\r\nContent-Disposition: {disposition}\r\n{extra}\r\n".encode()

    @property
    def data(self) -> bytes:
        return b"".join(self._parts) + f"--{self.boundary}--\r\n".encode()

    @property
    def headers(self) -> Mapping[str, str]:
        return {"Content-Type": f"multipart/form-data; boundary={self.boundary}"}
