"""Start and reach the rerun viewer: its command, environment, address and process group.

Every server the viewer starts is bound to 127.0.0.1, and the viewer runs with analytics off:
rerun's viewer skips its analytics pipeline whenever the ``CI`` environment variable is set
(``re_analytics``: "Analytics disabled on CI"), so the viewer process gets ``CI=1`` and no
``FORCE_RERUN_ANALYTICS``. Used by ``evorew review`` (:mod:`evorew.record.cli`) and the live
stream (:mod:`evorew.record.live`).
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
import urllib.parse
from pathlib import Path

LOCALHOST = "127.0.0.1"
#: The viewer's default gRPC port (rerun's own default).
DEFAULT_PORT = 9876


def viewer_env(base: dict[str, str] | None = None) -> dict[str, str]:
    """The environment for a rerun viewer process: ``base`` (default ``os.environ``) with
    analytics disabled (``CI`` set, ``FORCE_RERUN_ANALYTICS`` removed)."""
    env = dict(os.environ if base is None else base)
    env.setdefault("CI", "1")
    env.pop("FORCE_RERUN_ANALYTICS", None)
    return env


def viewer_command(
    files: list[Path],
    web: bool = False,
    port: int = DEFAULT_PORT,
    web_port: int = 9090,
    live: bool = False,
) -> list[str]:
    """The command that opens ``files`` in the viewer of the installed rerun-sdk.

    Native: ``python -m rerun_cli --bind 127.0.0.1 --port PORT FILES``. Web: adds
    ``--serve-web --web-viewer-port WEB_PORT``, which hosts the web viewer and its gRPC
    server on 127.0.0.1 only (checked with rerun 0.41.0: both listen on 127.0.0.1).
    ``live``: no files, a viewer that waits for a logging process to connect on PORT.
    """
    if not files and not live:
        raise ValueError("no recordings to open")
    cmd = [sys.executable, "-m", "rerun_cli", "--bind", LOCALHOST, "--port", str(port)]
    if web:
        cmd += ["--serve-web", "--web-viewer-port", str(web_port)]
    return cmd + [str(f) for f in files]


def web_viewer_url(port: int = DEFAULT_PORT, web_port: int = 9090, host: str = LOCALHOST) -> str:
    """The address that opens the web viewer *with* the recordings: the viewer page plus the
    gRPC proxy it must connect to (``?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3APORT%2Fproxy``, the
    form rerun 0.41.0 logs; the bare page opens rerun's empty welcome screen)."""
    proxy = f"rerun+http://{host}:{port}/proxy"
    return f"http://{host}:{web_port}?url={urllib.parse.quote(proxy, safe='')}"


def has_display(env: dict[str, str] | None = None) -> bool:
    """Whether a graphical browser can open here: macOS and Windows always, elsewhere only with
    an X11 or Wayland display (without one, Python's ``webbrowser`` would fall back to a text
    browser that takes over the terminal)."""
    env = os.environ if env is None else env
    return sys.platform in ("darwin", "win32") or bool(
        env.get("DISPLAY") or env.get("WAYLAND_DISPLAY")
    )


def open_in_browser(url: str) -> bool:
    """Open ``url`` in the system's browser when one exists (see :func:`has_display`);
    returns whether a browser was asked to open it."""
    import webbrowser

    if not has_display():
        return False
    try:
        return bool(webbrowser.get().open(url))
    except webbrowser.Error:
        return False


def wait_for_port(port: int, proc: subprocess.Popen, timeout_s: float = 30.0) -> bool:
    """Wait until something listens on 127.0.0.1:``port`` (True) or ``proc`` exits or the
    timeout passes (False)."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end and proc.poll() is None:
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex((LOCALHOST, port)) == 0:
                return True
        time.sleep(0.1)
    return False


def stop_process_group(proc: subprocess.Popen, timeout_s: float = 10.0) -> None:
    """Stop ``proc`` and every process of its group (started with ``start_new_session``)."""
    if proc.poll() is not None:
        return
    try:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout_s)
    except ProcessLookupError:
        pass
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
