"""The local web server behind ``bpy.ops.prt.view``: the browser viewer's bundled files
(``viewer/site/`` inside the extension) and one chosen .glb, for the system's browser.

Plain standard library, no bpy, so it is testable on its own. The rules:

- bound to 127.0.0.1 only, on a free port (0 by default); requests naming another host
  (``Host`` not 127.0.0.1 or localhost) are refused, so a web page cannot reach it
  through a rebound domain name;
- read-only: GET and HEAD of the site's files and of the one .glb at ``/model.glb``
  (the URL scheme of viewer/serve.mjs: the page opens ``/?file=model.glb``); no path
  outside the site, none through ``..`` or a hidden (dot) name, is served (404);
- every answer ``Cache-Control: no-store``, so a new export under the same URL is read
  afresh; .wasm as application/wasm (WebAssembly's streaming compile needs it), .js as
  text/javascript (module scripts need it);
- one server per Blender session (``view``): a second view swaps the served file; it
  stops after ``IDLE_SECONDS`` without a request, and on ``stop``, which
  ``view_operator`` calls when the add-on unregisters and, through ``atexit``, when
  Blender quits. The serving and the idle watch run in daemon threads, so they never
  hold Blender open.
"""

import http.server
import mimetypes
import pathlib
import threading
import time
import urllib.parse

HOST = "127.0.0.1"
IDLE_SECONDS = 30 * 60.0  # stop after this long without a request (seconds)
MODEL_URL = "/model.glb"
SITE = pathlib.Path(__file__).resolve().parents[2] / "viewer" / "site"  # the bundle (tests/scripts/bundle_viewer.py)
TYPES = {".html": "text/html; charset=utf-8", ".js": "text/javascript; charset=utf-8", ".wasm": "application/wasm",
         ".glb": "model/gltf-binary", ".json": "application/json", ".css": "text/css; charset=utf-8",
         ".png": "image/png"}


class ViewerServerError(Exception):
    """The viewer cannot be served; the message says what is wrong and what to do."""


def local_path(site: pathlib.Path, url_path: str) -> pathlib.Path | None:
    """The file of ``site`` that a request's URL path names, or None: outside the site,
    through ``..`` or a hidden name, not valid percent-encoded UTF-8, or no such file."""
    try:
        decoded = urllib.parse.unquote(url_path, errors="strict")
    except UnicodeDecodeError:
        return None
    parts = [p for p in decoded.split("/") if p]
    if any(p.startswith(".") or "\\" in p or "\0" in p for p in parts):  # "..", ".git", C:\ tricks
        return None
    path = (site.joinpath(*parts) if parts else site / "index.html").resolve()
    root = site.resolve()
    return path if path.is_relative_to(root) and path.is_file() else None


class _Handler(http.server.BaseHTTPRequestHandler):
    server: "_HTTPServer"
    timeout = 30  # seconds a connection may wait for its request: a browser's idle preconnect ends

    def do_GET(self):  # http.server's naming
        self._answer(body=True)

    def do_HEAD(self):
        self._answer(body=False)

    def _answer(self, body: bool) -> None:
        owner = self.server.owner
        host = (self.headers.get("Host") or "").rsplit(":", 1)[0]
        if host not in (HOST, "localhost"):
            return self._fail(403, f"{host or 'no host'}: this server answers 127.0.0.1 only")
        owner.touch()  # a refused request keeps nothing alive
        url_path = urllib.parse.urlsplit(self.path).path
        path = owner.files.get(url_path) or local_path(owner.site, url_path)
        try:
            data = path.read_bytes() if path is not None else None
        except OSError:
            data = None
        if data is None:
            return self._fail(404, f"{url_path}: not found")
        self.send_response(200)
        kind = TYPES.get(path.suffix.lower()) or mimetypes.guess_type(path.name)[0] or "application/octet-stream"
        self.send_header("Content-Type", kind)
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if body:
            self.wfile.write(data)

    def _fail(self, status: int, text: str) -> None:
        data = text.encode()
        self.send_response(status)
        self.send_header("Content-Type", "text/plain; charset=utf-8")
        self.send_header("Content-Length", str(len(data)))
        self.send_header("Cache-Control", "no-store")
        self.send_header("X-Content-Type-Options", "nosniff")
        self.end_headers()
        if self.command != "HEAD":
            self.wfile.write(data)

    def log_message(self, format, *args):
        pass  # Blender's console is no access log


class _HTTPServer(http.server.ThreadingHTTPServer):
    daemon_threads = True
    owner: "ViewerServer"


class ViewerServer:
    """The site folder and the served files (URL path -> local path; ``/model.glb`` is the
    chosen .glb) on 127.0.0.1:``port`` (0: a free one), until ``stop`` or
    ``idle_seconds`` without a request."""

    def __init__(self, site: pathlib.Path = SITE, port: int = 0, idle_seconds: float | None = None):
        if not (site / "index.html").is_file():
            raise ViewerServerError(f"The viewer's files are missing ({site}): reinstall PRT Bake from its zip "
                                    "(in a checkout, `make build` bundles them)")
        self.site = site
        self.files: dict[str, pathlib.Path] = {}
        self.idle_seconds = IDLE_SECONDS if idle_seconds is None else idle_seconds
        self._last = time.monotonic()
        self._stopped = threading.Event()
        self._lock = threading.Lock()  # the idle stop against a new view: never report a URL being stopped
        try:
            self._http = _HTTPServer((HOST, port), _Handler)
        except OSError as err:
            raise ViewerServerError(f"Could not start the viewer's server on {HOST}:{port}: {err}") from err
        self._http.owner = self
        self.port = self._http.server_address[1]
        threading.Thread(target=self._http.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True,
                         name="prt-viewer-server").start()
        threading.Thread(target=self._watch, daemon=True, name="prt-viewer-idle").start()

    @property
    def url(self) -> str:
        """The page opening the served .glb."""
        return f"http://{HOST}:{self.port}/?file={MODEL_URL.lstrip('/')}"

    @property
    def running(self) -> bool:
        return not self._stopped.is_set()

    def serve(self, glb: pathlib.Path) -> bool:
        """Serve ``glb`` at /model.glb from now on (counts as activity); False when the
        server has stopped (an idle stop may come first: then start another)."""
        with self._lock:
            if self._stopped.is_set():
                return False
            self.files[MODEL_URL] = pathlib.Path(glb).resolve()
            self.touch()
            return True

    def touch(self) -> None:
        self._last = time.monotonic()

    def stop(self) -> None:
        """Stop serving and free the port; harmless when already stopped."""
        with self._lock:
            self._stop_locked()

    def _stop_locked(self) -> None:
        if self._stopped.is_set():
            return
        self._stopped.set()
        self._http.shutdown()
        self._http.server_close()

    def _watch(self) -> None:
        step = min(max(self.idle_seconds / 4, 0.05), 10.0)  # seconds between looks
        while not self._stopped.wait(step):
            with self._lock:  # idle still, now that no view can slip in between
                if time.monotonic() - self._last > self.idle_seconds:
                    self._stop_locked()


_current: list[ViewerServer] = []  # the session's one server, while it runs


def view(glb: pathlib.Path) -> ViewerServer:
    """Serve ``glb`` from the session's server (started now if none runs) and return it."""
    if not (_current and _current[0].serve(glb)):
        _current[:] = [ViewerServer()]
        _current[0].serve(glb)
    return _current[0]


def current() -> ViewerServer | None:
    """The session's running server, if any."""
    return _current[0] if _current and _current[0].running else None


def stop() -> None:
    """Stop the session's server (the add-on's unregister, Blender quitting)."""
    while _current:
        _current.pop().stop()

