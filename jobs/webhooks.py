"""Webhooks: a job whose spec names ``notify.url`` has its status record POSTed there when it ends.

The pending notification is written in the transaction that ends the job (:meth:`jobs.store.Store._write`),
so a crash between the end and the delivery loses nothing: the process that ended the job delivers it
right after the commit (:func:`deliver`), and the API's sweeper delivers whatever is still due
(:func:`deliver_due`: never tried, or a failed try whose backoff passed). A delivery first *claims* the
notification with a conditional update (:meth:`jobs.store.Store.claim_notification`), so two sweepers never
both send it, and one answered with 2xx is never sent again. Each attempt is recorded on the job
(``notifications`` in its status record). Failed ones are retried with doubling backoff for
``webhook_retry_seconds`` after the job ended, then given up.

What is sent: ``POST <url>`` with the status record as JSON (the body's exact bytes are signed) and

- ``X-Freefree-Timestamp``: Unix seconds of this attempt (decimal ASCII);
- ``X-Freefree-Signature: sha256=<hex>``: HMAC-SHA256, under the principal's secret
  (``FREEFREE_WEBHOOK_SECRETS``), of ``<timestamp> + "." + <body>``;
- ``X-Freefree-Job``: the job's id.

Only hosts the operator lists in ``FREEFREE_WEBHOOK_ALLOW`` are ever contacted (checked at submission and
again before each delivery); redirects are not followed, proxies from the environment are not used, and
the connection, each read and the whole exchange are bounded in time, the response read to 4 KiB at most.
"""
from __future__ import annotations

import hashlib
import hmac
import json
import logging
import time
from typing import Optional
from urllib.parse import urlsplit

import httpx

from jobs.clock import now, parse_time, shift
from jobs.status import status_record
from jobs.store import Store

log = logging.getLogger("freefree.webhooks")

MAX_RESPONSE_BYTES = 4096
MAX_BACKOFF_SECONDS = 600.0
USER_AGENT = "freefree-webhook"


class WebhookRefused(ValueError):
    """A ``notify`` the service will not send (the API answers 422 with ``code``)."""

    def __init__(self, message: str, code: str):
        super().__init__(message)
        self.code = code


def _host_port(url: str) -> tuple[str, int]:
    parts = urlsplit(url)
    if parts.scheme not in ("http", "https") or not parts.hostname:
        raise WebhookRefused(f"notify.url: {url!r} is not an http(s) URL", "webhook_url_invalid")
    if parts.username is not None or parts.password is not None:
        raise WebhookRefused("notify.url: credentials in the URL are not accepted", "webhook_url_invalid")
    try:
        port = parts.port or (443 if parts.scheme == "https" else 80)
    except ValueError:
        raise WebhookRefused(f"notify.url: {url!r} has an invalid port", "webhook_url_invalid") from None
    return parts.hostname.lower(), port


def check_url(url: str, allowed: frozenset[str]) -> None:
    """Raise :class:`WebhookRefused` unless ``url``'s host (with its port, or any port) is in ``allowed``."""
    host, port = _host_port(url)
    shown = f"[{host}]" if ":" in host else host
    if host not in allowed and f"{shown}:{port}" not in allowed:
        raise WebhookRefused(f"notify.url: the host {shown}:{port} is not one webhooks may be sent to (the "
                             "operator allows them with FREEFREE_WEBHOOK_ALLOW)", "webhook_host_not_allowed")


def check_notify(spec_notify, settings, principal: str) -> None:
    """Pre-flight of a spec's ``notify`` (None: nothing to check): its host is allowed and the principal has a
    webhook secret to sign with."""
    if spec_notify is None:
        return
    check_url(spec_notify.url, settings.webhook_hosts())
    if principal not in settings.webhook_secret_table():
        raise WebhookRefused(f"notify: no webhook secret is configured for {principal!r} "
                             "(FREEFREE_WEBHOOK_SECRETS), so its webhooks could not be signed", "webhook_no_secret")


def signature(secret: str, timestamp: str, body: bytes) -> str:
    """The ``X-Freefree-Signature`` value: ``sha256=`` HMAC-SHA256(secret, timestamp + "." + body) in hex."""
    mac = hmac.new(secret.encode("utf-8"), timestamp.encode("ascii") + b"." + body, hashlib.sha256)
    return "sha256=" + mac.hexdigest()


def _backoff(attempt: int, base: float) -> float:
    return min(MAX_BACKOFF_SECONDS, base * 2.0 ** max(0, attempt - 1))


def _lease(settings) -> float:
    # longer than one delivery may take (the whole exchange is cut at 2 timeouts), so a live claim never lapses
    return 3.0 * settings.webhook_timeout_seconds + 30.0


def _post(url: str, body: bytes, headers: dict, timeout: float) -> tuple[Optional[int], Optional[str]]:
    """POST once: (status code, None) or (None, error). No redirects, no environment proxies, the exchange cut
    after 2 timeouts, at most MAX_RESPONSE_BYTES of the response read."""
    deadline = time.monotonic() + 2.0 * timeout
    try:
        with httpx.Client(timeout=httpx.Timeout(timeout), follow_redirects=False, trust_env=False) as client:
            with client.stream("POST", url, content=body, headers=headers) as resp:
                got = 0
                for chunk in resp.iter_raw():
                    got += len(chunk)
                    if got >= MAX_RESPONSE_BYTES or time.monotonic() > deadline:
                        break
                return resp.status_code, None
    except httpx.HTTPError as exc:
        return None, f"{type(exc).__name__}: {exc}"[:500]


def deliver(store: Store, settings, job_id: str) -> Optional[str]:
    """Deliver the job's webhook if it is due and this process claims it: "delivered", "retry", "given up",
    or None (not due, or another process has it)."""
    token = store.claim_notification(job_id, _lease(settings))
    if token is None:
        return None
    rec = store.get_job(job_id)
    url = ((rec or {}).get("spec") or {}).get("notify", {}).get("url")
    code, error = None, None
    secret = settings.webhook_secret_table().get(rec["owner"]) if rec else None
    try:
        if not url:
            raise WebhookRefused("the job names no notify.url", "webhook_url_invalid")
        check_url(url, settings.webhook_hosts())           # the operator may have narrowed the list since
        if secret is None:
            raise WebhookRefused(f"no webhook secret for {rec['owner']!r}", "webhook_no_secret")
    except WebhookRefused as exc:
        error = f"not sent: {exc}"
    if error is None:
        body = json.dumps(status_record(rec), separators=(",", ":")).encode("utf-8")
        ts = str(int(time.time()))
        headers = {"Content-Type": "application/json", "User-Agent": USER_AGENT, "X-Freefree-Job": job_id,
                   "X-Freefree-Timestamp": ts, "X-Freefree-Signature": signature(secret, ts, body)}
        code, error = _post(url, body, headers, settings.webhook_timeout_seconds)
        if code is not None and not 200 <= code < 300:
            error = f"HTTP {code}"
    ok = code is not None and 200 <= code < 300
    n_tried = len(rec.get("notifications") or []) + 1 if rec else 1
    retry_at = None
    if not ok:
        t0 = now()
        nxt = shift(t0, _backoff(n_tried, settings.webhook_backoff_seconds))
        since = (rec or {}).get("notify_since") or t0
        if parse_time(nxt) <= parse_time(shift(since, settings.webhook_retry_seconds)):
            retry_at = nxt
    n = store.record_notification(job_id, token, status_code=code, error=None if ok else error, delivered=ok,
                                  retry_at=retry_at)
    if n is None:
        log.warning("job %s: webhook attempt made, but its claim had lapsed (not recorded)", job_id)
        return None
    what = "delivered" if ok else "retry" if retry_at else "given up"
    (log.info if ok else log.warning)("job %s: webhook attempt %d: %s (%s)", job_id, n, what, code or error)
    return what


def deliver_quietly(store: Store, settings, job_id: str) -> None:
    """Deliver right after the job's end was committed; a failure is the sweeper's to retry."""
    try:
        deliver(store, settings, job_id)
    except Exception:  # noqa: BLE001 - the notification stays pending: the sweeper delivers it
        log.exception("job %s: webhook delivery failed; the sweeper retries it", job_id)


def deliver_due(store: Store, settings) -> dict[str, str]:
    """Deliver every due webhook this process claims (the sweeper): {job id: outcome}."""
    done = {}
    for jid in store.notifications_due():
        what = deliver(store, settings, jid)
        if what:
            done[jid] = f"webhook {what}"
    return done
