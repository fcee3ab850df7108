"""A webhook receiver for the tests: a tiny HTTP server on 127.0.0.1 that records every POST, and the
signature check a receiver makes."""
from __future__ import annotations

import hashlib
import hmac
import json
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


class Receiver:
    """A tiny HTTP server: records every POST (headers, body); answers with the codes queued in ``answers``
    (then 200), after ``delay`` seconds."""

    def __init__(self):
        self.hits: list[tuple[dict, bytes]] = []
        self.answers: list[int] = []
        self.delay = 0.0
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self):
                body = self.rfile.read(int(self.headers.get("Content-Length") or 0))
                time.sleep(receiver.delay)
                receiver.hits.append(({k.lower(): v for k, v in self.headers.items()}, body))
                code = receiver.answers.pop(0) if receiver.answers else 200
                self.send_response(code)
                self.send_header("Content-Length", "2")
                self.end_headers()
                self.wfile.write(b"ok")

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.port = self.server.server_address[1]
        self.url = f"http://127.0.0.1:{self.port}/hook"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()

    def reset(self):
        self.hits.clear()
        self.answers.clear()
        self.delay = 0.0

    def wait_hits(self, n: int, timeout: float = 30.0) -> list[tuple[dict, bytes]]:
        t0 = time.monotonic()
        while len(self.hits) < n:
            assert time.monotonic() - t0 < timeout, f"{len(self.hits)} deliveries after {timeout} s, not {n}"
            time.sleep(0.05)
        return list(self.hits)


def verify_delivery(headers: dict, body: bytes, secret: str) -> dict:
    """Check the signature as a receiver would: HMAC-SHA256 of timestamp "." body under the secret."""
    ts = headers["x-freefree-timestamp"]
    want = "sha256=" + hmac.new(secret.encode(), ts.encode() + b"." + body, hashlib.sha256).hexdigest()
    assert hmac.compare_digest(headers["x-freefree-signature"], want)
    assert abs(time.time() - int(ts)) < 300
    doc = json.loads(body)
    assert headers["x-freefree-job"] == doc["id"]
    return doc
