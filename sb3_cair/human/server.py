"""
The teaching page and its server: a Starlette app (served by uvicorn in a background thread) with the page at
``<base>/`` and a websocket at ``<base>/ws`` (:attr:`TeachingServer.base`: the session's own path). The websocket
sends the session's controls (``{"type": "controls", "mode", "held", "paused", "steps_per_second", "hold", "teaching",
"signals", "started", "task"}``) on connect and whenever they change, every
new frame (a JSON status line, then the JPEG bytes), and ``{"type": "ended"}`` when the run is over. It receives the person's
messages (JSON objects):

- ``{"type": "feedback", "value": 1 | -1}``: a press (in toggle mode it sets the held value);
- ``{"type": "toggle", "value": 1 | -1 | 0}``: hold a value, or clear it (0);
- ``{"type": "start"}``: start a session that waits for the person (``FeedbackSource(wait_for_start=True)``);
- ``{"type": "mode", "mode": "press" | "toggle"}``; ``{"type": "pause"}``; ``{"type": "resume"}``;
  ``{"type": "pace", "steps_per_second": x}``; ``{"type": "hold", "hold": "pace" | "updates"}`` (what to keep when
  learning falls behind); ``{"type": "stop_teaching"}``;
- ``{"type": "shown", "seq": n}``: the page displayed frame ``n`` (for the frame latency).

A message that is not JSON, of an unknown type or with a bad value is answered with ``{"type": "error", ...}``,
logged and counted (:attr:`TeachingServer.rejected`); training never sees it, and the handler never raises. A message
over ``max_message_bytes`` closes its connection (websocket code 1009, "message too big"; the page reconnects).

Several pages may be open at once (up to ``max_pages``): each gets every frame, and each is told how many pages are
open and whether it teaches (``{"type": "pages", "open": n, "role": "teach" | "watch"}``). By default each may teach
(their signals are merged in arrival order, each tagged with its client); with ``single_teacher=True`` only one page
teaches, the first to connect while no page does (the others watch, and what they send to drive the session is
refused): a reload of the teaching page teaches again. When the last page disconnects and none connects within
``hold_grace`` seconds (a reload), a held toggle value is cleared (nobody is watching any more).

Only the person's own page can talk to the server, whatever the address it listens on:

- **A token, always.** The printed address carries it (``?token=...``). The first page load sets it as an
  ``HttpOnly``, ``SameSite=Strict`` cookie and the page removes it from the address bar, so reloads and reconnects
  use the cookie. Requests without the token (cookie or query) get HTTP 403 (websocket: refused before the
  handshake completes).
- **The cookie stays with this server.** Browsers send a host's cookies to every port of it, so the page, its icon
  and its websocket live under a path of their own (:attr:`TeachingServer.base`, ``/s/`` and a hash of the token),
  and the cookie is scoped to that path: another server on this machine never receives it. ``/`` with the token
  redirects there.
- **Origin and Host checked.** A websocket whose ``Origin`` header is not the server's own origin is refused (other
  web pages open in the same browser cannot drive the session). Every request's ``Host`` must be one of the
  server's names (the loopback names, or the configured host), which stops DNS rebinding (HTTP 400).
- **No framing, no foreign content:** ``X-Frame-Options: DENY`` and a Content-Security-Policy with
  ``frame-ancestors 'none'`` and scripts only by the page's nonce.
- **Limits:** message size (``max_message_bytes``), open pages (``max_pages``), presses waiting for a step
  (:attr:`~sb3_cair.human.source.FeedbackSource.max_pending`) and the log of rejections (the last
  :data:`REJECTED_KEPT`, all counted in :attr:`TeachingServer.rejected_count`).

By default the server listens on 127.0.0.1 only. Listening elsewhere needs ``allow_remote=True``.
"""

from __future__ import annotations

import asyncio
import hashlib
import json
import logging
import secrets
import socket
import threading
from collections import deque
from importlib import resources
from typing import Any
from urllib.parse import urlsplit

from sb3_cair.human.guard import (
    LOOPBACK,
    LOOPBACK_NAMES,
    SecurityHeaders,
    check_remote,
    is_loopback,
    machine_names,
    token_matches,
)
from sb3_cair.human.source import FeedbackSource

logger = logging.getLogger("sb3_cair.human")

#: The cookie that carries the session's token after the first page load (its name ends with the port: cookies are
#: shared between the ports of one host, and two sessions must not overwrite each other's).
COOKIE = "sb3_cair_teach"
#: How many rejections :attr:`TeachingServer.rejected` keeps (all are counted), and how many are logged.
REJECTED_KEPT, REJECTED_LOGGED = 200, 50
#: The page's icon (a ball on a table), served without the token: it says nothing about the session.
FAVICON = (
    '<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 32 32"><rect width="32" height="32" rx="6" fill="#2c2f36"/>'
    '<circle cx="16" cy="16" r="9" fill="#27ae60"/></svg>'
)


def _require_server_packages() -> None:
    try:
        import starlette  # noqa: F401
        import uvicorn  # noqa: F401
        import websockets  # noqa: F401
    except ImportError as error:
        raise ImportError(
            f"The teaching page needs starlette, uvicorn and websockets ({error.name} is missing): "
            "pip install 'sb3-cair[human]'."
        ) from None


def page_html() -> str:
    """The teaching page (``sb3_cair/human/page.html``)."""
    return resources.files("sb3_cair.human").joinpath("page.html").read_text(encoding="utf-8")


def _reject_json_constant(name: str) -> Any:
    raise ValueError(f"{name} is not a number a page sends")


class TeachingServer:
    """
    Serves the teaching page for ``source`` (see the module docstring).

    :param source: the session's feedback source
    :param host: the address to listen on (127.0.0.1 by default)
    :param port: the port (0: any free one; :attr:`url` says which)
    :param allow_remote: must be True to listen on anything but loopback
    :param token: the token to require (default: a fresh random one); :attr:`url` carries it
    :param task: one line the page shows: what the task is and what the person is teaching
    :param max_pages: pages open at once at most (a further one is told so and closed)
    :param max_message_bytes: the largest message a page may send
    :param allowed_hosts: the names the ``Host`` header may carry (default: the loopback names, or ``host`` and this
        machine's name when listening elsewhere)
    :param hold_grace: seconds after the last page closes before a held toggle value is cleared (a reloaded page
        finds it still held)
    :param single_teacher: only one page at a time may teach (see the module docstring); False: every page may
    :param saved_to: where the session is saved, told to the pages when the run has ended (``None``: not told)
    :param reference: what the same entry reached without a teacher, drawn beside the session's episodes by the
        page's live view (:func:`sb3_cair.human.progress.no_teacher_reference`; ``None``: nothing drawn)
    """

    #: the messages that drive the session (refused from a page that watches)
    DRIVING = frozenset({"start", "feedback", "toggle", "mode", "pause", "resume", "pace", "hold", "stop_teaching"})

    def __init__(
        self,
        source: FeedbackSource,
        host: str = LOOPBACK,
        port: int = 0,
        allow_remote: bool = False,
        token: str | None = None,
        task: str = "",
        max_pages: int = 4,
        max_message_bytes: int = 4096,
        allowed_hosts: list[str] | None = None,
        hold_grace: float = 2.0,
        single_teacher: bool = False,
        saved_to: str | None = None,
        reference: dict[str, Any] | None = None,
    ):
        check_remote(host, allow_remote)
        if token is not None and (not isinstance(token, str) or not token.isascii() or not token.strip()):
            raise ValueError(f"token must be a non-empty ASCII string, got {token!r}.")
        for name, value in (("max_pages", max_pages), ("max_message_bytes", max_message_bytes)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}.")
        self.source, self.host, self.port = source, host, int(port)
        self.token = token if token is not None else secrets.token_urlsafe(16)
        self.task = str(task)
        self.max_pages, self.max_message_bytes = max_pages, max_message_bytes
        self.hold_grace = float(hold_grace)
        if allowed_hosts is None:
            allowed_hosts = list(LOOPBACK_NAMES) if is_loopback(host) else [host, *machine_names(), *LOOPBACK_NAMES]
            allowed_hosts = [h for h in allowed_hosts if h not in ("0.0.0.0", "::")]
        self.allowed_hosts = [h.strip("[]").lower() for h in allowed_hosts]
        self.rejected: deque[str] = deque(maxlen=REJECTED_KEPT)  # why each of the latest rejections was rejected
        self.rejected_count = 0
        self.clients: set[str] = set()
        self.single_teacher, self.saved_to = bool(single_teacher), saved_to
        self.reference = reference
        #: the page that teaches, with ``single_teacher`` (None: none does now)
        self.teacher: str | None = None
        self._server: Any = None
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ the app

    def app(self) -> Any:
        _require_server_packages()
        from starlette.applications import Starlette
        from starlette.middleware import Middleware
        from starlette.middleware.trustedhost import TrustedHostMiddleware
        from starlette.requests import Request
        from starlette.responses import HTMLResponse, Response
        from starlette.routing import Route, WebSocketRoute
        from starlette.websockets import WebSocket

        async def page(request: Request) -> Any:
            if not self._authorized(request.query_params.get("token"), request.cookies.get(self.cookie)):
                return self._refused_page(request)
            nonce = secrets.token_urlsafe(12)
            html = page_html().replace("<script>", f'<script nonce="{nonce}">', 1)
            csp = (
                f"default-src 'none'; script-src 'nonce-{nonce}'; style-src 'unsafe-inline'; img-src 'self' blob:; "
                f"connect-src 'self' ws://{request.headers.get('host', '')}; "
                "frame-ancestors 'none'; base-uri 'none'; form-action 'none'"
            )
            response = HTMLResponse(html, headers={"Content-Security-Policy": csp})
            response.set_cookie(self.cookie, self.token, httponly=True, samesite="strict", path=f"{self.base}/")
            return response

        async def favicon(request: Request) -> Any:
            return Response(FAVICON, media_type="image/svg+xml")

        async def websocket(ws: WebSocket) -> None:
            client = f"{ws.client.host}:{ws.client.port}" if ws.client else "?"
            why = self._refuse_websocket(ws.headers.get("origin"), ws.query_params.get("token"), ws.cookies.get(self.cookie))
            if why is not None:
                self._reject(f"websocket from {client}: {why}")
                await ws.close(code=1008)  # before accepting: the handshake gets HTTP 403
                return
            await ws.accept()
            if len(self.clients) >= self.max_pages:
                refusal = self._reject(f"websocket from {client}: {self.max_pages} pages are open already")
                await ws.send_text(json.dumps({**refusal, "fatal": True}))
                await ws.close(code=1008)
                return
            self.clients.add(client)
            if self.single_teacher and self.teacher is None:
                self.teacher = client
            logger.info("teaching page connected: %s (%d open)", client, len(self.clients))
            sender = asyncio.create_task(self._send_updates(ws, client))
            try:
                while True:
                    message = await ws.receive()
                    if message["type"] == "websocket.disconnect":
                        break
                    reply = self.handle(message.get("text"), client, binary=message.get("bytes") is not None)
                    if reply is not None:
                        await ws.send_text(json.dumps(reply))
            except Exception as error:  # a broken connection must not reach training
                logger.info("teaching page %s: connection ended (%s)", client, type(error).__name__)
            finally:
                sender.cancel()
                self.clients.discard(client)
                if self.teacher == client:
                    self.teacher = None
                logger.info("teaching page disconnected: %s (%d open)", client, len(self.clients))
                if not self.clients and self.source.held != 0:
                    asyncio.get_running_loop().call_later(self.hold_grace, self._clear_if_nobody_watches)

        routes = [Route("/", self._root), Route("/favicon.svg", favicon), Route(f"{self.base}/", page),
                  Route(f"{self.base}/favicon.svg", favicon), WebSocketRoute(f"{self.base}/ws", websocket)]  # fmt: skip
        app = Starlette(routes=routes, middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=self.allowed_hosts)])
        return SecurityHeaders(app)

    async def _root(self, request: Any) -> Any:
        """The address without the session's path: sent on to it with the token, else refused."""
        from starlette.responses import RedirectResponse

        token = request.query_params.get("token")
        if not self._authorized(token):
            return self._refused_page(request)
        return RedirectResponse(f"{self.base}/?token={token}", status_code=303)

    def _refused_page(self, request: Any) -> Any:
        """HTTP 403 for a page request without the token, the rejection logged."""
        from starlette.responses import PlainTextResponse

        where = request.client.host if request.client else "?"
        self._reject(f"page request from {where}: no or wrong token")
        return PlainTextResponse(
            "This teaching session needs its token: open the address the teaching command printed (http://...?token=...).",
            403,
        )

    def _clear_if_nobody_watches(self) -> None:
        if not self.clients and self.source.held != 0:
            self.source.toggle(0, client="server: last page closed")

    @property
    def cookie(self) -> str:
        """The name of the cookie that carries the token (one per port)."""
        return f"{COOKIE}_{self.port}"

    @property
    def base(self) -> str:
        """The path the page, its icon and its websocket live under, the cookie's path: ``/s/`` and 16 hex digits of
        the token's SHA-256 (a server given the same token serves the same path, so a reloaded page finds it)."""
        return "/s/" + hashlib.sha256(self.token.encode()).hexdigest()[:16]

    def _authorized(self, *candidates: Any) -> bool:
        return any(token_matches(candidate, self.token) for candidate in candidates)

    def _origin_allowed(self, origin: str) -> bool:
        try:
            parts = urlsplit(origin)
            port = parts.port
        except ValueError:
            return False
        return parts.scheme == "http" and (parts.hostname or "") in self.allowed_hosts and port == self.port

    def _refuse_websocket(self, origin: str | None, *tokens: Any) -> str | None:
        """Why a websocket handshake is refused (None: it is not). Browsers always send Origin; other clients need not."""
        if origin is not None and not self._origin_allowed(origin):
            return f"foreign Origin {origin[:100]!r}"
        if not self._authorized(*tokens):
            return "no or wrong token"
        return None

    def _reject(self, why: str) -> dict[str, str]:
        self.rejected.append(why)
        self.rejected_count += 1
        if self.rejected_count <= REJECTED_LOGGED:
            logger.warning("teaching page: rejected %s", why)
        elif self.rejected_count == REJECTED_LOGGED + 1:
            logger.warning("teaching page: more than %d rejections; counted from now on, not logged", REJECTED_LOGGED)
        return {"type": "error", "message": why}

    def _controls_message(self) -> dict[str, Any]:
        return {"type": "controls", **self.source.controls(), "task": self.task}

    def role(self, client: str) -> str:
        """``"teach"`` if the page ``client`` may teach, else ``"watch"``."""
        return "teach" if not self.single_teacher or self.teacher == client else "watch"

    async def _send_updates(self, ws: Any, client: str = "") -> None:
        """The controls on connect and on each change, the pages open, the no-teacher reference on connect, the
        episodes (all on connect, then each as it ends), every new frame, and "ended" at the end."""
        seq, version, pages, episodes = -1, -1, None, 0
        if self.reference is not None:
            await ws.send_text(json.dumps({"type": "reference", **self.reference}))
        while True:
            if self.source.controls_version != version:
                version = self.source.controls_version
                await ws.send_text(json.dumps(self._controls_message()))
            if (len(self.clients), self.role(client)) != pages:
                pages = (len(self.clients), self.role(client))
                await ws.send_text(json.dumps({"type": "pages", "open": pages[0], "role": pages[1]}))
            if self.source.episode_count > episodes:
                new = self.source.episodes(episodes)
                await ws.send_text(json.dumps({"type": "episodes", "first": episodes, "episodes": new}))
                episodes += len(new)
            if self.source.closed:
                ended = {"type": "ended", **({"saved_to": self.saved_to} if self.saved_to is not None else {})}
                await ws.send_text(json.dumps(ended))
                await ws.close(code=1000)
                return
            frame = self.source.latest()
            if frame is not None and frame.seq != seq:
                seq = frame.seq
                await ws.send_text(json.dumps({"type": "frame", "seq": frame.seq, **frame.status}))
                await ws.send_bytes(frame.data)
            await asyncio.to_thread(self.source.wait_for_update, seq, version, 0.5)

    def handle(self, text: str | None, client: str = "", binary: bool = False) -> dict[str, Any] | None:
        """Act on one message from a page; returns the reply (an error) or None. Never raises."""
        try:
            return self._handle(text, client, binary)
        except Exception as error:  # whatever a page sends, the session goes on
            return self._reject(f"message from {client} could not be handled ({type(error).__name__})")

    def _handle(self, text: str | None, client: str, binary: bool) -> dict[str, Any] | None:
        if binary or text is None:
            return self._reject(f"binary message from {client}: messages are JSON text")
        if len(text) > self.max_message_bytes:
            return self._reject(f"message from {client} of {len(text)} characters: at most {self.max_message_bytes}")
        try:
            message = json.loads(text, parse_constant=_reject_json_constant)
        except (ValueError, RecursionError) as error:  # not JSON, too deep, an integer of thousands of digits
            why = error.msg if isinstance(error, json.JSONDecodeError) else str(error)[:80] or type(error).__name__
            return self._reject(f"message from {client} is not JSON a page sends ({why}): {text[:80]!r}")
        if not isinstance(message, dict):
            return self._reject(f"message from {client} is not a JSON object: {text[:80]!r}")
        kind = message.get("type")
        if isinstance(kind, str) and kind in self.DRIVING and self.role(client) != "teach":
            return self._reject(f"message {str(kind)[:40]!r} from {client}: this page watches (another page teaches)")
        return self._act(kind, message, client)

    def _act(self, kind: Any, message: dict[str, Any], client: str) -> dict[str, Any] | None:
        """Carry out one parsed message of a page that may send it; the reply (an error) or None."""
        try:
            if kind == "feedback":
                self.source.press(message.get("value"), client)  # type: ignore[arg-type]
            elif kind == "toggle":
                self.source.toggle(message.get("value"), client)  # type: ignore[arg-type]
            elif kind == "mode":
                self.source.set_mode(message.get("mode"), client)  # type: ignore[arg-type]
            elif kind == "start":
                self.source.start(client)
            elif kind == "pause":
                self.source.pause(client)
            elif kind == "resume":
                self.source.resume(client)
            elif kind == "pace":
                self.source.set_pace(message.get("steps_per_second"), client)  # type: ignore[arg-type]
            elif kind == "hold":
                self.source.set_hold(message.get("hold"), client)  # type: ignore[arg-type]
            elif kind == "stop_teaching":
                self.source.stop_teaching(client)
            elif kind == "shown":
                seq = message.get("seq")
                if not isinstance(seq, int) or isinstance(seq, bool):
                    raise ValueError(f"seq must be an integer, got {str(seq)[:40]!r}")
                self.source.frame_shown(seq)
            else:
                return self._reject(f"message from {client} of unknown type {str(kind)[:40]!r}")
        except ValueError as error:
            return self._reject(f"message {str(kind)[:40]!r} from {client}: {str(error)[:200]}")
        return None

    # ------------------------------------------------------------------ running

    @property
    def url(self) -> str:
        """The page's address, with the token."""
        host = self.host if is_loopback(self.host) or self.host not in ("0.0.0.0", "::") else socket.gethostname()
        if ":" in host:
            host = f"[{host}]"
        return f"http://{host}:{self.port}{self.base}/?token={self.token}"

    def start(self, timeout: float = 10.0) -> str:
        """Serve in a background thread; returns :attr:`url` once the server listens."""
        import uvicorn

        config = uvicorn.Config(
            self.app(),
            host=self.host,
            port=self.port,
            log_level="warning",
            ws="websockets-sansio",
            ws_max_size=self.max_message_bytes,
            limit_concurrency=self.max_pages + 8,
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, name="sb3-cair-teaching-page", daemon=True)
        self._thread.start()
        waited = 0.0
        while not self._server.started:
            if not self._thread.is_alive() or waited > timeout:
                raise RuntimeError(f"the teaching page's server did not start on {self.host}:{self.port}.")
            threading.Event().wait(0.02)
            waited += 0.02
        self.port = self._server.servers[0].sockets[0].getsockname()[1]
        return self.url

    def stop(self) -> None:
        if self._server is not None:
            self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout=10)
