"""The meshcat server process that ssmm_pin owns.

The meshcat 0.3.2 server that ``meshcat.Visualizer()`` spawns itself pipes its output and never
reads it; after ~64 KB of tracebacks (one per browser tab that disconnects) it blocks and every
HTTP request hangs. :class:`MeshcatServer` starts the server with its output going to a log
file instead, and stops it by its process id.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from ssmm_pin.errors import ViewerError


class MeshcatServer:
    """A meshcat server process owned by ssmm_pin.

    Its output goes to ``log_path``; ``zmq_url`` and ``web_url`` are read from it. The server
    picks free ports itself (a busy port moves it to the next one). With ``page``, it also serves
    that HTML file at ``page_url`` (:mod:`ssmm_pin.viz.meshcat.page_server`). ``stop()`` (also on
    context exit) terminates it by its process id.
    """

    def __init__(self, log_path: str | Path | None = None, timeout: float = 20.0, page: str | Path | None = None):
        self.log_path = Path(log_path) if log_path else Path(tempfile.mkstemp(prefix="meshcat-", suffix=".log")[1])
        self._log = open(self.log_path, "w")
        self.page_url = None
        command = [sys.executable, "-u", "-m", "meshcat.servers.zmqserver"]
        if page is not None:  # the same server also serves ssmm_pin's page (same origin as the websocket)
            command = [sys.executable, "-u", "-m", "ssmm_pin.viz.meshcat.page_server", "--page", str(page)]
        self.proc = subprocess.Popen(
            command,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
        self.zmq_url = self.web_url = None
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            text = self.log_path.read_text()
            zmq = re.search(r"zmq_url=(\S+)", text)
            web = re.search(r"web_url=(\S+)", text)
            page_url = re.search(r"page_url=(\S+)", text)
            if zmq and web and (page is None or page_url):
                self.zmq_url, self.web_url = zmq.group(1), web.group(1)
                self.page_url = page_url.group(1) if page_url else None
                break
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        if self.zmq_url is None:
            self.stop()
            raise ViewerError(f"meshcat server did not start within {timeout} s; its log: {self.log_path}")

    def stop(self) -> None:
        """Terminate the server (and its process group) if it runs."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
                self.proc.wait(timeout=5)
            except (ProcessLookupError, subprocess.TimeoutExpired):
                os.killpg(self.proc.pid, signal.SIGKILL)
        self._log.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
