"""``clutch-twin view``: the page's HTTP server and the CLI verb.

Standard library only (``http.server.ThreadingHTTPServer``) with Server-Sent
Events: the stream is one-way (bench → page), which is what SSE is; the
browser's ``EventSource`` reconnects by itself, and the few operator commands
are plain POSTs.  A websocket library would add a dependency for nothing the
page needs.

Routes: ``/`` the page, ``/static/<file>`` its assets (package data, no CDN),
``/api/meta`` mode and options, ``/api/stats`` the subscriber's counters (live),
``/api/events`` the live stream (SSE: a
snapshot, then an update at most every ``push_period``), ``/api/bag`` a bag's
data (``--bag``), ``POST /api/command`` an operator command.

Security: binds 127.0.0.1 unless ``--host`` says otherwise (printed warning).
Requests whose ``Host`` (or ``Origin``) header is not this server are refused
(no DNS rebinding).  Commands are refused unless ``--allow-commands``; then each
needs the token printed at start-up in an ``Authorization: Bearer`` header (the
page takes it from the URL fragment ``#token=...``, which browsers never send).
Every refused command request is logged with the client address and why.
"""
from __future__ import annotations

import argparse
import gzip
import hmac
import json
import queue
import secrets
import signal
import sys
import threading
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from pathlib import Path
from typing import Any, Callable

__all__ = ["Hub", "ViewError", "ViewServer", "add_view_parser", "bind_warning", "run_view"]

COMMANDS = ("start", "abort", "estop", "release")
DEFAULT_PORT = 8780
STATIC_TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8",
                ".css": "text/css; charset=utf-8", ".svg": "image/svg+xml",
                ".png": "image/png"}
MAX_BODY = 4096


class ViewError(Exception):
    """Bad options of ``clutch-twin view`` (exit code 2)."""


def _say(text: str) -> None:
    sys.stderr.write(f"clutch-twin view: {text}\n")
    sys.stderr.flush()


def static_file(name: str) -> bytes | None:
    """A file of the page's assets (``clutch_twin/view/static``), or None."""
    if "/" in name or name.startswith(".") or Path(name).suffix not in STATIC_TYPES:
        return None
    ref = resources.files("clutch_twin.view").joinpath("static", name)
    return ref.read_bytes() if ref.is_file() else None


# --------------------------------------------------------------------- the hub


class Hub:
    """The live stream: pages register a queue; a thread sends them what changed.

    Every ``period`` [s] it takes the model's update with the model's lock held
    and hands the encoded event to the pages registered at that moment; a page
    registers with its snapshot under the same lock.  A page that falls more
    than ``depth`` events behind is dropped (its EventSource reconnects and
    gets a fresh snapshot).
    """

    def __init__(self, model: Any, clock: Callable[[], float], period: float = 0.05,
                 depth: int = 200) -> None:
        self.model = model
        self.clock = clock
        self.period = period
        self.depth = depth
        self.clients: set[queue.Queue[bytes | None]] = set()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="view-hub", daemon=True)
        self.sent = 0

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        with self.model.lock:
            for q in self.clients:
                _offer(q, None)
        self._thread.join(timeout=2.0)

    def register(self) -> tuple[queue.Queue[bytes | None], bytes]:
        q: queue.Queue[bytes | None] = queue.Queue(maxsize=self.depth)
        with self.model.lock:
            snapshot = self.model.snapshot_locked(self.clock())
            self.clients.add(q)
        return q, event(snapshot)

    def unregister(self, q: queue.Queue[bytes | None]) -> None:
        with self.model.lock:
            self.clients.discard(q)

    def _run(self) -> None:
        while not self._stop.wait(self.period):
            self.step()

    def step(self) -> None:
        """One push: what changed to every page; with no page, forget it (cheap)."""
        with self.model.lock:
            if not self.clients:
                # a page that comes gets a snapshot, not the pending samples
                self.model.drop_update_locked()
                return
            update = self.model.take_update_locked(self.clock())
            targets = list(self.clients)
        if update is None:
            return
        data = event(update)
        self.sent += 1
        for q in targets:
            if not _offer(q, data):
                with self.model.lock:
                    self.clients.discard(q)
                _offer(q, None, force=True)


def _offer(q: queue.Queue[bytes | None], item: bytes | None, force: bool = False) -> bool:
    try:
        q.put_nowait(item)
        return True
    except queue.Full:
        if force:
            try:
                q.get_nowait()
                q.put_nowait(item)
            except (queue.Empty, queue.Full):
                pass
        return False


def event(payload: Any) -> bytes:
    """One Server-Sent Event carrying ``payload`` as JSON."""
    return b"data: " + json.dumps(payload, separators=(",", ":"), allow_nan=False).encode() \
        + b"\n\n"


# ------------------------------------------------------------------- server


class ViewServer(ThreadingHTTPServer):
    """The view's HTTP server; what it serves is set by :func:`run_view`."""

    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int], *, mode: str, meta: dict[str, Any],
                 hub: Hub | None = None, bag_json: bytes | None = None,
                 command: Callable[[str], tuple[bool, str]] | None = None,
                 allow_commands: bool = False, token: str | None = None,
                 check_host: bool = True,
                 stats: Callable[[], dict[str, Any]] | None = None) -> None:
        super().__init__(address, ViewHandler)
        self.mode = mode
        self.meta = dict(meta, mode=mode, commands=bool(allow_commands))
        self.hub = hub
        self.bag_gz = gzip.compress(bag_json, 6) if bag_json is not None else None
        self.command = command
        self.allow_commands = allow_commands
        self.token = token
        self.check_host = check_host
        self.stats = stats
        self.rejected = 0
        self.accepted = 0
        port = self.server_address[1]
        host = address[0]
        self.allowed_hosts = {f"127.0.0.1:{port}", f"localhost:{port}", f"[::1]:{port}",
                              f"{host}:{port}", f"[{host}]:{port}"}

    @property
    def port(self) -> int:
        return int(self.server_address[1])


class ViewHandler(BaseHTTPRequestHandler):
    server: ViewServer
    protocol_version = "HTTP/1.1"
    server_version = "clutch-twin-view"

    def log_message(self, format: str, *args: Any) -> None:  # noqa: A002 - base signature
        pass  # the page polls nothing; errors and commands are logged where they happen

    # ---------------------------------------------------------------- helpers
    def _send(self, status: int, body: bytes, ctype: str = "application/json",
              extra: dict[str, str] | None = None) -> None:
        self.send_response(status)
        self.send_header("Content-Type", ctype)
        self.send_header("Content-Length", str(len(body)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        for key, value in (extra or {}).items():
            self.send_header(key, value)
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(body)

    def _json(self, status: int, payload: Any) -> None:
        self._send(status, json.dumps(payload).encode())

    def _host_ok(self) -> bool:
        if not self.server.check_host:
            return True
        host = self.headers.get("Host", "")
        origin = self.headers.get("Origin")
        ok = host in self.server.allowed_hosts
        if ok and origin is not None:
            ok = origin.split("://", 1)[-1] in self.server.allowed_hosts
        if not ok:
            _say(f"refused a request from {self.client_address[0]} for Host {host!r}"
                 + (f", Origin {origin!r}" if origin else "") + " (not this server)")
            self._json(HTTPStatus.MISDIRECTED_REQUEST, {"error": "wrong Host or Origin"})
        return ok

    # ----------------------------------------------------------------- routes
    def do_GET(self) -> None:  # noqa: N802 - http.server's naming
        if not self._host_ok():
            return
        path = self.path.split("?", 1)[0]
        if path in ("/", "/index.html"):
            self._send(200, static_file("index.html") or b"", STATIC_TYPES[".html"])
        elif path.startswith("/static/"):
            name = path[len("/static/"):]
            body = static_file(name)
            if body is None:
                self._json(404, {"error": f"no asset {name}"})
            else:
                self._send(200, body, STATIC_TYPES[Path(name).suffix])
        elif path == "/api/meta":
            self._json(200, self.server.meta)
        elif path == "/api/stats" and self.server.stats is not None:
            self._json(200, self.server.stats())
        elif path == "/api/events" and self.server.hub is not None:
            self._events()
        elif path == "/api/bag" and self.server.bag_gz is not None:
            self._send(200, self.server.bag_gz, "application/json",
                       {"Content-Encoding": "gzip"})
        else:
            self._json(404, {"error": f"no such resource {path}"})

    def _events(self) -> None:
        hub = self.server.hub
        assert hub is not None
        q, first = hub.register()
        try:
            self.send_response(200)
            self.send_header("Content-Type", "text/event-stream")
            self.send_header("Cache-Control", "no-store")
            self.end_headers()
            self.wfile.write(b"retry: 1000\n\n" + first)
            self.wfile.flush()
            while True:
                try:
                    item = q.get(timeout=10.0)
                except queue.Empty:
                    item = b": keep-alive\n\n"
                if item is None:
                    break
                self.wfile.write(item)
                self.wfile.flush()
        except (BrokenPipeError, ConnectionResetError, TimeoutError):
            pass
        finally:
            hub.unregister(q)
            self.close_connection = True

    def do_POST(self) -> None:  # noqa: N802
        if not self._host_ok():
            return
        if self.path != "/api/command":
            self._json(404, {"error": f"no such resource {self.path}"})
            return
        length = int(self.headers.get("Content-Length") or 0)
        body = self.rfile.read(min(length, MAX_BODY)) if length > 0 else b""
        try:
            action = json.loads(body or b"{}").get("action")
        except (ValueError, AttributeError):
            action = None
        server = self.server
        who = self.client_address[0]
        if not server.allow_commands or server.command is None:
            return self._reject(HTTPStatus.FORBIDDEN, who, action,
                                "commands are disabled (start the view with --allow-commands)")
        auth = self.headers.get("Authorization", "")
        given = auth[len("Bearer "):].strip() if auth.startswith("Bearer ") else ""
        if not given or server.token is None or not hmac.compare_digest(given, server.token):
            return self._reject(HTTPStatus.UNAUTHORIZED, who, action,
                                "no token" if not given else "wrong token")
        if action not in COMMANDS:
            return self._reject(HTTPStatus.BAD_REQUEST, who, action,
                                f"unknown action (known: {', '.join(COMMANDS)})")
        ok, message = server.command(action)
        server.accepted += 1
        _say(f"command {action} from {who}: {message}")
        self._json(200 if ok else HTTPStatus.CONFLICT, {"ok": ok, "message": message})

    def _reject(self, status: int, who: str, action: Any, why: str) -> None:
        self.server.rejected += 1
        _say(f"rejected command {action!r} from {who}: {why}")
        self._json(status, {"ok": False, "message": why})


# ---------------------------------------------------------------------- CLI


def _check(args: argparse.Namespace) -> None:
    if not 0 <= args.port <= 65535:
        raise ViewError(f"--port {args.port}: must be 0..65535 (0 = any free port)")
    if not 0 <= args.foxglove_port <= 65535:
        raise ViewError(f"--foxglove-port {args.foxglove_port}: must be 0..65535")
    if not args.rate > 0 or args.rate > 1000:
        raise ViewError(f"--rate {args.rate}: must be in (0, 1000] Hz")
    if not args.window > 0:
        raise ViewError(f"--window {args.window}: must be > 0 s")
    if args.bag is not None and (args.allow_commands or args.foxglove):
        raise ViewError("--allow-commands and --foxglove need a live bench, not --bag")
    if not args.namespace.startswith("/"):
        raise ViewError(f"--namespace {args.namespace!r}: must be absolute (e.g. /bench)")


def bind_warning(host: str, commands: bool = False) -> str | None:
    """The warning printed for a bind address reachable from other machines, or None."""
    import ipaddress

    if host == "localhost":
        return None
    try:
        if ipaddress.ip_address(host).is_loopback:
            return None
    except ValueError:
        pass   # a host name: it may resolve to anything
    return (f"WARNING: serving on {host}, not only on this machine: anyone who can reach it "
            "sees the bench" + (" (commands still need the token)" if commands else ""))


def run_view(args: argparse.Namespace, ready: Callable[[ViewServer], None] | None = None,
             stop: threading.Event | None = None) -> int:
    """Serve until SIGINT/SIGTERM (or ``stop``); the exit code."""
    _check(args)
    host = args.host or "127.0.0.1"
    warning = bind_warning(host, args.allow_commands)
    if warning:
        _say(warning)
    stop = stop or threading.Event()
    meta = {"namespace": args.namespace, "window": args.window, "rate": args.rate}
    cleanup: list[Callable[[], None]] = []
    token = secrets.token_urlsafe(18) if args.allow_commands else None
    try:
        if args.bag is not None:
            from clutch_twin.view.bagsource import load_bag

            payload = load_bag(args.bag, args.namespace, args.rate)
            meta["bag"] = str(args.bag)
            server = ViewServer((host, args.port), mode="bag", meta=meta,
                                bag_json=json.dumps(payload, separators=(",", ":")).encode(),
                                check_host=host not in ("0.0.0.0", "::"))
        else:
            hub, node = _start_live(args, host, cleanup)
            server = ViewServer((host, args.port), mode="live", meta=meta, hub=hub,
                                command=node.command, allow_commands=args.allow_commands,
                                token=token, check_host=host not in ("0.0.0.0", "::"),
                                stats=node.stats)
            hub.start()
            cleanup.append(hub.stop)
        cleanup.append(server.server_close)
        thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.5},
                                  name="view-http", daemon=True)
        thread.start()
        cleanup.append(server.shutdown)
        shown = f"[{host}]" if ":" in host else host
        url = f"http://{shown}:{server.port}/"
        print(f"clutch-twin view: serving {url} ({server.mode}"
              + (f", {args.bag}" if args.bag else f", namespace {args.namespace}") + ")",
              flush=True)
        if token is not None:
            print(f"clutch-twin view: commands enabled; token {token}", flush=True)
            print(f"clutch-twin view: open {url}#token={token}", flush=True)
        else:
            print("clutch-twin view: commands disabled (read-only; --allow-commands "
                  "enables them)", flush=True)
        if ready is not None:
            ready(server)
        with _Signals(stop):
            while not stop.wait(0.5):
                pass
    finally:
        for fn in reversed(cleanup):
            try:
                fn()
            except Exception as exc:  # noqa: BLE001 - keep closing the rest
                _say(f"while stopping: {exc}")
    return 0


def _start_live(args: argparse.Namespace, host: str, cleanup: list[Callable[[], None]]
                ) -> tuple[Hub, Any]:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from clutch_twin.nodes.common import ensure_localhost_discovery
    from clutch_twin.view.live import ViewNode
    from clutch_twin.view.panels import ViewModel

    ensure_localhost_discovery()
    bridge = None
    if args.foxglove:
        from clutch_twin.view.foxglove_live import FoxgloveBridge

        bridge = FoxgloveBridge(host, args.foxglove_port)
        cleanup.append(bridge.stop)
        print(f"clutch-twin view: Foxglove WebSocket on ws://{host}:{bridge.port} "
              "(Foxglove: Open connection → Foxglove WebSocket)", flush=True)
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    cleanup.append(context.try_shutdown)
    model = ViewModel(args.window, args.rate, args.namespace)
    node = ViewNode(model, rate=args.rate, bridge=bridge, context=context,
                    namespace=args.namespace,
                    parameter_overrides=[Parameter("use_sim_time", value=args.use_sim_time)])
    cleanup.append(node.destroy_node)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    done = threading.Event()

    def spin() -> None:
        try:
            while not done.is_set() and context.ok():
                # only the answers of the controller's services wake it (ViewNode's doc)
                executor.spin_once(timeout_sec=0.5)
        except Exception as exc:  # noqa: BLE001 - the context went away at shutdown
            if not done.is_set():
                _say(f"subscriber stopped: {exc}")

    thread = threading.Thread(target=spin, name="view-ros", daemon=True)
    thread.start()

    def stop_spin() -> None:
        done.set()
        thread.join(timeout=3.0)
        executor.shutdown(timeout_sec=0)

    cleanup.append(stop_spin)
    return Hub(model, node.now), node


class _Signals:
    def __init__(self, stop: threading.Event) -> None:
        self.stop = stop
        self._old: dict[int, Any] = {}

    def __enter__(self) -> _Signals:
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old[sig] = signal.signal(sig, lambda *_: self.stop.set())
        return self

    def __exit__(self, *exc: Any) -> None:
        for sig, old in self._old.items():
            signal.signal(sig, old)


def _view_command(args: argparse.Namespace) -> int:
    try:
        return run_view(args)
    except ViewError as exc:
        print(f"clutch-twin view: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        print(f"clutch-twin view: error: cannot serve on {args.host or '127.0.0.1'}:"
              f"{args.port}: {exc.strerror or exc}", file=sys.stderr)
        return 2


def add_view_parser(subparsers: Any) -> argparse.ArgumentParser:
    """Add ``clutch-twin view`` to ``subparsers``."""
    p = subparsers.add_parser(
        "view", help="the operator's view of the running bench (or a bag) in a browser",
        description="Serve a page with live strip charts of the bench topics, the program "
                    "state, interlocks, watchdog and /diagnostics, on 127.0.0.1.  Offline: "
                    "the page's assets ship with the package.")
    p.add_argument("--bag", metavar="BAG", help="play this recorded bag (time slider) instead "
                   "of the live bench")
    p.add_argument("--port", type=int, default=DEFAULT_PORT,
                   help=f"HTTP port (default {DEFAULT_PORT}; 0 = any free port)")
    p.add_argument("--host", help="bind address (default 127.0.0.1; another address is served "
                   "with a warning)")
    p.add_argument("--allow-commands", action="store_true",
                   help="enable start/abort/e-stop from the page; each command needs the "
                        "token printed at start-up")
    p.add_argument("--foxglove", action="store_true",
                   help="also serve the Foxglove WebSocket protocol (foxglove-sdk)")
    p.add_argument("--foxglove-port", type=int, default=8765,
                   help="Foxglove WebSocket port (default 8765)")
    p.add_argument("--namespace", default="/bench", help="bench namespace (default /bench)")
    p.add_argument("--rate", type=float, default=50.0,
                   help="display rate per signal [Hz] (default 50)")
    p.add_argument("--window", type=float, default=30.0,
                   help="history kept for a page that (re)connects [s] (default 30)")
    p.add_argument("--use-sim-time", action="store_true",
                   help="stamp messages without a header with /clock time (sim-time benches)")
    p.set_defaults(func=_view_command)
    return p
