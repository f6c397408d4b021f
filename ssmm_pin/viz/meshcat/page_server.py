"""The meshcat server with one more page, ssmm_pin's view of the scene, at ``/ssmm/``.

meshcat's websocket refuses pages of another origin (HTTP 403), so ssmm_pin's live page (the
scene with its camera, minimap and legend) is served by the same server as the scene:

    python -m ssmm_pin.viz.meshcat.page_server --page FILE

prints ``zmq_url=``, ``web_url=`` (meshcat's own page) and ``page_url=`` (``FILE``, read at
each request, so a rewritten file is what the next browser gets). Started and stopped by
:class:`~ssmm_pin.viz.meshcat.MeshcatServer`.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import tornado.web
from meshcat.servers import zmqserver


class PageHandler(tornado.web.RequestHandler):
    """Serves one file as an HTML page, never cached."""

    def initialize(self, path: str) -> None:
        self.path = Path(path)

    def get(self) -> None:
        self.set_header("Content-Type", "text/html; charset=utf-8")
        self.set_header("Cache-Control", "no-store")
        self.write(self.path.read_bytes())


class PageBridge(zmqserver.ZMQWebSocketBridge):
    """meshcat's bridge (ZeroMQ in, websocket out) with :class:`PageHandler` at ``/ssmm/``."""

    page: str = ""

    def make_app(self):
        app = super().make_app()
        app.add_handlers(r".*", [(r"/ssmm/?", PageHandler, {"path": self.page})])
        return app


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--page", required=True, help="the HTML file served at /ssmm/")
    args = ap.parse_args(argv)
    PageBridge.page = args.page
    bridge = PageBridge()
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)
    print(f"page_url={bridge.web_url.replace('/static/', '/ssmm/')}", flush=True)
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
