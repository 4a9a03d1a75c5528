"""
The teaching page and its server: a Starlette app (served by uvicorn in a background thread) with the page at ``/``
and a websocket at ``/ws`` that sends every new frame (a JSON status line, then the JPEG bytes) and receives the
person's messages. Messages (JSON objects):

- ``{"type": "feedback", "value": 1 | -1}``: a press (in toggle mode it sets the held value);
- ``{"type": "toggle", "value": 1 | -1 | 0}``: hold a value, or clear it (0);
- ``{"type": "mode", "mode": "press" | "toggle"}``; ``{"type": "pause"}``; ``{"type": "resume"}``;
  ``{"type": "pace", "steps_per_second": x}``; ``{"type": "stop_teaching"}``;
- ``{"type": "shown", "seq": n}``: the page displayed frame ``n`` (for the frame latency).

A message that is not JSON, of an unknown type or with a bad value is answered with ``{"type": "error", ...}``,
logged and counted (:attr:`TeachingServer.rejected`); training never sees it. Several pages may be open at once:
each gets every frame and each may teach (their signals are merged in arrival order, each tagged with its client).
When the last page disconnects, a held toggle value is cleared (nobody is watching any more).

By default the server listens on 127.0.0.1 only. Listening elsewhere needs ``allow_remote=True``, and then every
request must carry the session's token (``?token=...`` in the page's address, which :attr:`TeachingServer.url`
includes); a wrong token gets HTTP 403 / websocket close 1008, logged.
"""

from __future__ import annotations

import asyncio
import ipaddress
import json
import logging
import secrets
import socket
import threading
from importlib import resources
from typing import Any

from sb3_cair.human.source import FeedbackSource

logger = logging.getLogger("sb3_cair.human")

LOOPBACK = "127.0.0.1"


def _is_loopback(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return host == "localhost"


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


class TeachingServer:
    """
    Serves the teaching page for ``source`` (see the module docstring).

    :param source: the session's feedback source
    :param host: the address to listen on (127.0.0.1 by default)
    :param port: the port (0: any free one; :attr:`url` says which)
    :param allow_remote: must be True to listen on anything but loopback; a token is then required
    :param token: the token to require (default: none on loopback, a fresh random one otherwise)
    """

    def __init__(
        self,
        source: FeedbackSource,
        host: str = LOOPBACK,
        port: int = 0,
        allow_remote: bool = False,
        token: str | None = None,
    ):
        if not _is_loopback(host) and not allow_remote:
            raise ValueError(
                f"Listening on {host!r} lets other machines reach the teaching page: pass allow_remote=True "
                "(--listen-anywhere on the command line); every request then needs the session's token."
            )
        self.source, self.host, self.port = source, host, int(port)
        self.token = token if token is not None else (secrets.token_urlsafe(16) if not _is_loopback(host) else None)
        self.rejected: list[str] = []  # why each rejected message or connection was rejected
        self.clients: set[str] = set()
        self._server: Any = None
        self._thread: threading.Thread | None = None

    # ------------------------------------------------------------------ the app

    def app(self) -> Any:
        _require_server_packages()
        from starlette.applications import Starlette
        from starlette.requests import Request
        from starlette.responses import HTMLResponse, PlainTextResponse
        from starlette.routing import Route, WebSocketRoute
        from starlette.websockets import WebSocket

        async def page(request: Request) -> Any:
            if not self._authorized(request.query_params.get("token")):
                self._reject(f"page request from {request.client.host if request.client else '?'}: wrong token")
                return PlainTextResponse("wrong or missing token: open the address the teaching command printed", 403)
            return HTMLResponse(page_html())

        async def websocket(ws: WebSocket) -> None:
            client = f"{ws.client.host}:{ws.client.port}" if ws.client else "?"
            if not self._authorized(ws.query_params.get("token")):
                self._reject(f"websocket from {client}: wrong token")
                await ws.close(code=1008)
                return
            await ws.accept()
            self.clients.add(client)
            logger.info("teaching page connected: %s (%d open)", client, len(self.clients))
            sender = asyncio.create_task(self._send_frames(ws))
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
                logger.info("teaching page disconnected: %s (%d open)", client, len(self.clients))
                if not self.clients and self.source.held != 0:
                    self.source.toggle(0, client="server: last page closed")

        return Starlette(routes=[Route("/", page), WebSocketRoute("/ws", websocket)])

    def _authorized(self, token: str | None) -> bool:
        return self.token is None or (token is not None and secrets.compare_digest(token, self.token))

    def _reject(self, why: str) -> dict[str, str]:
        self.rejected.append(why)
        logger.warning("teaching page: rejected %s", why)
        return {"type": "error", "message": why}

    async def _send_frames(self, ws: Any) -> None:
        last = -1
        while True:
            frame = self.source.latest()
            if frame is not None and frame.seq != last:
                last = frame.seq
                await ws.send_text(json.dumps({"type": "frame", "seq": frame.seq, **frame.status}))
                await ws.send_bytes(frame.data)
            await asyncio.sleep(0.004)

    def handle(self, text: str | None, client: str = "", binary: bool = False) -> dict[str, Any] | None:
        """Act on one message from a page; returns the reply (an error) or None. Never raises."""
        if binary or text is None:
            return self._reject(f"binary message from {client}: messages are JSON text")
        try:
            message = json.loads(text)
        except json.JSONDecodeError:
            return self._reject(f"message from {client} is not JSON: {text[:80]!r}")
        if not isinstance(message, dict):
            return self._reject(f"message from {client} is not a JSON object: {text[:80]!r}")
        kind = message.get("type")
        try:
            if kind == "feedback":
                self.source.press(message.get("value"), client)  # type: ignore[arg-type]
            elif kind == "toggle":
                self.source.toggle(message.get("value"), client)  # type: ignore[arg-type]
            elif kind == "mode":
                self.source.set_mode(message.get("mode"))  # type: ignore[arg-type]
            elif kind == "pause":
                self.source.pause()
            elif kind == "resume":
                self.source.resume()
            elif kind == "pace":
                self.source.set_pace(message.get("steps_per_second"))  # type: ignore[arg-type]
            elif kind == "stop_teaching":
                self.source.stop_teaching()
            elif kind == "shown":
                seq = message.get("seq")
                if not isinstance(seq, int) or isinstance(seq, bool):
                    raise ValueError(f"seq must be an integer, got {seq!r}")
                self.source.frame_shown(seq)
            else:
                return self._reject(f"message from {client} of unknown type {kind!r}")
        except ValueError as error:
            return self._reject(f"message {kind!r} from {client}: {error}")
        return None

    # ------------------------------------------------------------------ running

    @property
    def url(self) -> str:
        """The page's address (with the token when one is required)."""
        host = self.host if _is_loopback(self.host) or self.host not in ("0.0.0.0", "::") else socket.gethostname()
        return f"http://{host}:{self.port}/" + (f"?token={self.token}" if self.token else "")

    def start(self, timeout: float = 10.0) -> str:
        """Serve in a background thread; returns :attr:`url` once the server listens."""
        import uvicorn

        config = uvicorn.Config(self.app(), host=self.host, port=self.port, log_level="warning", ws="websockets-sansio")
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
