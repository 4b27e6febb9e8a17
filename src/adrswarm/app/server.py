r"""Serving the design page on a local address (Panel on a Bokeh/Tornado server).

:func:`make_server` builds the server without starting it; :func:`serve` starts it, prints the
address and runs until interrupted. The page listens on 127.0.0.1 by default and accepts
websocket connections only from the address it serves, so another origin cannot drive it.
Port 0 picks a free port. All sessions share one preview cache.
"""

from __future__ import annotations

import contextlib
import logging
import socket

from adrswarm.app.preview import Preview, PreviewSettings
from adrswarm.app.sources import one_line
from adrswarm.scenario import Scenario

__all__ = ["make_server", "serve", "spawned", "free_port", "DEFAULT_ADDRESS", "DEFAULT_PORT"]

log = logging.getLogger(__name__)

DEFAULT_ADDRESS = "127.0.0.1"
DEFAULT_PORT = 5006
TITLE = "adrswarm design"


def free_port(address: str = DEFAULT_ADDRESS) -> int:
    """A port that is free on ``address`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((address, 0))
        return int(s.getsockname()[1])


def make_server(
    scenario: Scenario,
    source: str = "",
    *,
    address: str = DEFAULT_ADDRESS,
    port: int = DEFAULT_PORT,
    settings: PreviewSettings | None = None,
    seed: int = 0,
    describe=None,
):
    """A Bokeh server (not started) serving one :class:`~adrswarm.app.page.DesignPage` per session at ``/``;
    ``describe`` words refusals (default :func:`adrswarm.app.sources.one_line`)."""
    import panel as pn

    from adrswarm.app.page import DesignPage

    if port == 0:
        port = free_port(address)
    preview = Preview(settings)

    def page():
        return DesignPage(scenario, source, preview=preview, seed=seed, describe=describe or one_line).view()

    origins = [f"{address}:{port}"] + ([f"localhost:{port}"] if address == DEFAULT_ADDRESS else [])
    return pn.serve(
        {"/": page},
        address=address,
        port=port,
        websocket_origin=origins,
        show=False,
        start=False,
        title=TITLE,
        verbose=False,
    )


def serve(scenario: Scenario, source: str = "", *, address=DEFAULT_ADDRESS, port=DEFAULT_PORT, show=False, **kw):
    """Serve the page until interrupted; prints ``serving the design page at URL``."""
    server = make_server(scenario, source, address=address, port=port, **kw)
    server.start()
    url = f"http://{address}:{server.port}/"
    print(f"serving the design page at {url} (Ctrl-C stops it)", flush=True)
    if show:
        import webbrowser

        server.io_loop.add_callback(webbrowser.open, url)
    try:
        server.io_loop.start()
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()


@contextlib.contextmanager
def spawned(arguments=(), timeout: float = 180.0):
    """``python -m adrswarm app ARGUMENTS --port 0`` in a child process; yields the page's URL and
    terminates (then kills) the process on exit. For browser tests and benchmarks."""
    import re
    import subprocess
    import sys
    import threading
    import time

    proc = subprocess.Popen(
        [sys.executable, "-m", "adrswarm", "app", *arguments, "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        url, seen = None, []
        deadline = time.monotonic() + timeout
        while url is None and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line and proc.poll() is not None:
                break
            seen.append(line)
            if (m := re.search(r"serving the design page at (http://[^ ]+/)", line)) is not None:
                url = m.group(1)
        if url is None:
            raise RuntimeError(f"the design page did not start within {timeout:g} s: {''.join(seen).strip()}")
        # keep reading what the server prints, so that a full pipe never blocks it
        threading.Thread(target=lambda: seen.extend(proc.stdout), name="adrswarm-app-output", daemon=True).start()
        yield url
    finally:
        proc.terminate()
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(20)
