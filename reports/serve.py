"""``bench report serve``: the HTML report folder over HTTP on 127.0.0.1, so its replays play.

A static server is all the viewer needs (its wasm and the recordings are plain files of the
folder); Python's own, with the MIME type browsers require to compile wasm as it streams.
"""

from __future__ import annotations

import functools
import http.server
import sys
from pathlib import Path
from typing import ClassVar

REPORT_PAGE = "report.html"


class _Handler(http.server.SimpleHTTPRequestHandler):
    extensions_map: ClassVar[dict[str, str]] = {
        **http.server.SimpleHTTPRequestHandler.extensions_map,
        ".wasm": "application/wasm",
        ".rrd": "application/octet-stream",
        ".js": "text/javascript",
    }

    def log_message(self, format, *args):  # one line per request is noise for a report
        pass


class _Server(http.server.ThreadingHTTPServer):
    daemon_threads = True

    def handle_error(self, request, client_address):
        # A browser that closes the tab mid-download (the wasm is 49 MB) is no error.
        if isinstance(sys.exc_info()[1], ConnectionError):
            return
        super().handle_error(request, client_address)


def make_server(folder: Path | str, port: int = 0) -> http.server.ThreadingHTTPServer:
    """A server of ``folder`` on 127.0.0.1:``port`` (0: a free port), not yet serving.

    Raises FileNotFoundError when ``folder`` holds no HTML report.
    """
    folder = Path(folder)
    if not (folder / REPORT_PAGE).is_file():
        raise FileNotFoundError(
            f"{folder} holds no {REPORT_PAGE}; write one with `bench report --html`"
        )
    handler = functools.partial(_Handler, directory=str(folder))
    return _Server(("127.0.0.1", port), handler)


def page_url(server: http.server.ThreadingHTTPServer) -> str:
    host, port = server.server_address[:2]
    return f"http://{host}:{port}/{REPORT_PAGE}"
