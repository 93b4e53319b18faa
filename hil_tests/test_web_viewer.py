"""The web viewer ``--rerun-serve`` hosts, loaded in headless Chromium (Debian's ``chromium`` package):
the screenshot must show plot lines, not a blank page or the loading screen.

Chromium's ``--screenshot`` fires at the page's load event, long before the viewer's WebAssembly has
compiled and drawn. So the page loaded is a wrapper served here: the viewer in a full-window iframe, and
an image whose response this server holds back, which holds the load event (and the screenshot) back
until the viewer has had time to draw.
"""

from __future__ import annotations

import shutil
import subprocess
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from tools.processes import free_tcp_port, record_afap, running, stop

VIEWER_DRAW_S = 30.0  # a software-rendered viewer on a busy 2-core machine
SATURATED = 60  # max - min channel: plot lines are coloured; the viewer's chrome and text are grey
MIN_LINE_PIXELS = 2000

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no chromium on PATH (Debian: apt-get install chromium)"
)


def _wrapper_server(viewer_url: str) -> ThreadingHTTPServer:
    page = (
        f'<html><body style="margin:0"><iframe src="{viewer_url}" style="border:0;width:100vw;'
        'height:100vh"></iframe><img src="/hold" style="display:none"></body></html>'
    ).encode()
    released = threading.Event()

    class Wrapper(BaseHTTPRequestHandler):
        def do_GET(self) -> None:
            if self.path == "/hold":
                released.wait(VIEWER_DRAW_S)
            body, kind = (b"GIF89a", "image/gif") if self.path == "/hold" else (page, "text/html")
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, format: str, *args: object) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", free_tcp_port()), Wrapper)
    server.daemon_threads = True
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _line_pixels(png) -> int:
    from PIL import Image  # rerun-sdk's own dependency

    pixels = np.asarray(Image.open(png).convert("RGB"), dtype=np.int16)
    return int(np.count_nonzero(pixels.max(axis=2) - pixels.min(axis=2) > SATURATED))


def test_served_web_viewer_draws_the_dashboards_plots(tmp_path):
    log = tmp_path / "run.blf"
    record_afap(log, "--vehicle", "lmtv", "--duration", "20", "--truth", str(tmp_path / "run.truth.jsonl"))
    web_port, grpc_port = free_tcp_port(), free_tcp_port()
    serve = ["dashboard", str(log), "--rerun-serve", "--rerun-web-port", str(web_port)]
    serve += ["--rerun-grpc-port", str(grpc_port)]
    with running("tools.cli", serve, log=tmp_path / "dashboard.log") as dashboard:
        served = tmp_path / "dashboard.log"
        for _ in range(600):
            if "serving until" in served.read_text() or dashboard.poll() is not None:
                break
            threading.Event().wait(0.1)
        assert "serving until" in served.read_text(), served.read_text()
        viewer = f"http://127.0.0.1:{web_port}/?url=rerun+http://127.0.0.1:{grpc_port}/proxy"
        server = _wrapper_server(viewer)
        try:
            shot = tmp_path / "viewer.png"
            chromium = subprocess.run(
                [
                    CHROMIUM,
                    "--headless",
                    "--no-sandbox",  # the tests run as root in CI containers
                    "--use-angle=swiftshader",  # no GPU: WebGL in software
                    "--enable-unsafe-swiftshader",
                    "--window-size=1600,1000",
                    f"--screenshot={shot}",
                    f"http://127.0.0.1:{server.server_address[1]}/",
                ],
                capture_output=True,
                text=True,
                timeout=VIEWER_DRAW_S + 90,
            )
        finally:
            server.shutdown()
        assert shot.is_file(), chromium.stderr[-2000:]
        assert stop(dashboard) == 0, served.read_text()
    pixels = _line_pixels(shot)
    print(f"{pixels} coloured pixels in {shot}")
    assert pixels >= MIN_LINE_PIXELS, f"the viewer drew no plots (see {shot})"
