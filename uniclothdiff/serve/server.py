"""Starting the service: loopback by default, a bearer token required anywhere else.

The token comes from the environment variable UNICLOTHDIFF_TOKEN or a file (--token-file; the
first line, stripped). Bound to a non-loopback address without a token, the service refuses to start.
"""
from __future__ import annotations

import gc
import ipaddress
import os
import signal
import stat
import sys
import threading
import time
from pathlib import Path

TOKEN_ENV = "UNICLOTHDIFF_TOKEN"
MIN_TOKEN_CHARS = 16


def is_loopback(host: str) -> bool:
    """True for localhost, 127.0.0.0/8 and ::1."""
    if host.lower() == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def read_token(token_file: str | None = None, environ=os.environ) -> str | None:
    """The configured token (file first, then the environment), or None; ValueError (one line) if unusable."""
    if token_file:
        path = Path(token_file)
        if not path.is_file():
            raise ValueError(f"--token-file {path}: file not found")
        mode = path.stat().st_mode
        if mode & (stat.S_IRWXG | stat.S_IRWXO):
            print(f"warning: {path} is readable by other users (chmod 600 {path})", file=sys.stderr)
        lines = path.read_text().splitlines()
        token, source = (lines[0].strip() if lines else ""), f"--token-file {path}"
    elif environ.get(TOKEN_ENV):
        token, source = environ[TOKEN_ENV].strip(), TOKEN_ENV
    else:
        return None
    if len(token) < MIN_TOKEN_CHARS or not token.isprintable() or " " in token:
        raise ValueError(f"{source}: the token must be at least {MIN_TOKEN_CHARS} printable characters without "
                         f"spaces (e.g. `python -c 'import secrets; print(secrets.token_urlsafe(32))'`)")
    return token


def resolve_token(host: str, token_file: str | None = None, environ=os.environ) -> str | None:
    """The token to enforce; ValueError when binding beyond loopback without one."""
    token = read_token(token_file, environ)
    if token is None and not is_loopback(host):
        raise ValueError(f"--host {host} is not a loopback address: set {TOKEN_ENV} or --token-file so that "
                         f"requests need a bearer token (or bind to 127.0.0.1)")
    return token


def uvicorn_config(app, host: str, port: int, log_level: str = "info"):
    import uvicorn

    return uvicorn.Config(app, host=host, port=port, log_level=log_level, server_header=False, proxy_headers=False,
                          timeout_keep_alive=5, access_log=log_level in ("debug", "info"))


def serve(bundle: str | Path, host: str = "127.0.0.1", port: int = 8000, token_file: str | None = None,
          threads: int | None = None, log_level: str = "info", self_check: bool = False) -> None:
    """Check the token rule, load and verify the bundle (and, with self_check, that it reproduces its check
    plans here), then serve until interrupted."""
    from .app import create_app
    from .bundle import load_bundle
    from .engine import Engine

    token = resolve_token(host, token_file)  # before anything slow: a refusal is immediate
    engine = Engine(load_bundle(bundle), threads)
    b = engine.bundle
    if not engine.code_matches_bundle:
        print(f"warning: this checkout's code differs from the bundle's (code_sha256 {b.manifest.get('code_sha256')}; "
              f"`uniclothdiff provenance HASH` names its commit)", file=sys.stderr)
    if self_check:
        from .stage import self_check as check

        diffs = check(engine)
        print("serve: self-check passed (" + ", ".join(f"{g}: waypoints within {d:.1e} m" for g, d in diffs.items())
              + ")", file=sys.stderr)
    print(f"serve: bundle {b.bundle_id} ({', '.join(b.garments)}) on http://{host}:{port} "
          f"(docs at /docs, {'bearer token required' if token else 'no token: loopback only'})", file=sys.stderr)
    Service(engine, create_app(engine, token), host, port, log_level).run()


class Service:
    """The service as `uniclothdiff serve` runs it: uvicorn (HTTP, decoding, validation) in a background
    thread, the engine's model work on the thread that calls run() — the main thread, where torch's CPU
    threads run fastest (engine.py). SIGTERM and Ctrl+C shut it down gracefully."""

    def __init__(self, engine, app, host: str = "127.0.0.1", port: int = 8000, log_level: str = "info"):
        import uvicorn

        self.engine, self.host = engine, host
        self.server = uvicorn.Server(uvicorn_config(app, host, port, log_level))
        self._stopped = threading.Event()

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.server.servers[0].sockets[0].getsockname()[1]}"

    def _http(self) -> None:
        try:
            self.server.run()
        finally:
            self._stopped.set()

    def stop(self) -> None:
        self.server.should_exit = True

    def run(self, on_ready=None) -> None:
        """Serve until stopped; on_ready(url), if given, runs in its own thread once requests are accepted."""
        # The bundle, torch and the app live as long as the process: frozen, the collector's full passes scan only
        # what requests allocate (over the ~250k objects of a loaded tiny bundle, one pass held the GIL 120-165 ms).
        gc.collect()
        gc.freeze()
        http = threading.Thread(target=self._http, daemon=True, name="uniclothdiff-http")
        http.start()
        while not self.server.started:
            if self._stopped.is_set():
                raise ValueError(f"could not serve on {self.host}:{self.server.config.port} (see the log above)")
            time.sleep(0.02)
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, lambda *_: self.stop())
        if on_ready is not None:
            threading.Thread(target=on_ready, args=(self.url,), daemon=True).start()
        try:
            self.engine.serve_forever(self._stopped)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()
            http.join(timeout=30)


class BackgroundServer:
    """The service in a background thread on a free loopback port (tests, notebooks); the model work runs
    in the request threads (see Service for the main-thread arrangement of `uniclothdiff serve`).

        with BackgroundServer(create_app(engine)) as url:
            Client(url).healthz()
    """

    def __init__(self, app, host: str = "127.0.0.1", port: int = 0, log_level: str = "warning"):
        import uvicorn

        self.server = uvicorn.Server(uvicorn_config(app, host, port, log_level))
        self.thread = threading.Thread(target=self.server.run, daemon=True)
        self.host = host

    def __enter__(self) -> str:
        self.thread.start()
        deadline = time.monotonic() + 30
        while not self.server.started:
            if not self.thread.is_alive() or time.monotonic() > deadline:
                raise RuntimeError("the service did not start")
            time.sleep(0.02)
        port = self.server.servers[0].sockets[0].getsockname()[1]
        return f"http://{self.host}:{port}"

    def __exit__(self, *exc) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)
