"""``bench report serve``: the HTML report folder over HTTP on 127.0.0.1, so its replays play.

A static server is all the viewer needs (its wasm and the recordings are plain files of the
folder); Python's own, with the MIME type browsers require to compile wasm as it streams.
It serves regular files inside the folder and nothing else: no directory listing, no symbolic
link (one planted in the folder could point anywhere on the machine), no path with ``..``;
``/`` redirects to the report page, and a request it cannot map answers 400 or 404.
"""

from __future__ import annotations

import functools
import http.server
import os
import stat
import sys
import urllib.parse
from http import HTTPStatus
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

    def send_head(self):
        """The response head of a regular file of the folder, opened; else an error status."""
        parts = _request_parts(self.path)
        if parts is None:
            self.send_error(HTTPStatus.BAD_REQUEST, "Bad request path")
            return None
        if not parts:
            self.send_response(HTTPStatus.FOUND)
            self.send_header("Location", f"/{REPORT_PAGE}")
            self.send_header("Content-Length", "0")
            self.end_headers()
            return None
        handle = _open_inside(Path(self.directory), parts)
        if handle is None:
            self.send_error(HTTPStatus.NOT_FOUND, "File not found")
            return None
        try:
            size = os.fstat(handle.fileno()).st_size
            self.send_response(HTTPStatus.OK)
            self.send_header("Content-type", self.guess_type(parts[-1]))
            self.send_header("Content-Length", str(size))
            self.end_headers()
            return handle
        except BaseException:
            handle.close()
            raise

    def list_directory(self, path):  # never reached through send_head; refused regardless
        self.send_error(HTTPStatus.NOT_FOUND, "File not found")
        return None


def _request_parts(raw: str) -> list[str] | None:
    """The path components of a request (query and fragment dropped); None when it is not a
    plain relative path: a NUL or control character, a backslash, ``.`` or ``..``."""
    try:
        path = urllib.parse.unquote(raw.split("?", 1)[0].split("#", 1)[0], errors="strict")
    except UnicodeDecodeError:
        return None
    if not path.startswith("/") or any(ord(c) < 32 or c in "\\\x7f" for c in path):
        return None
    parts = [p for p in path.split("/") if p]
    if any(p in (".", "..") for p in parts):
        return None
    return parts


def _open_inside(folder: Path, parts: list[str]):
    """The regular file ``folder/parts…`` opened for reading, or None when a component is a
    symbolic link or missing, or the end is not a regular file. Every component is opened
    relative to its parent with ``O_NOFOLLOW``, so a link swapped in meanwhile is not
    followed either."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    directory = getattr(os, "O_DIRECTORY", 0)
    try:
        fd = os.open(folder, os.O_RDONLY | directory)
    except OSError:
        return None
    try:
        for part in parts[:-1]:
            child = os.open(part, flags | directory, dir_fd=fd)
            os.close(fd)
            fd = child
        handle_fd = os.open(parts[-1], flags, dir_fd=fd)
    except (OSError, ValueError):
        os.close(fd)
        return None
    os.close(fd)
    if not stat.S_ISREG(os.fstat(handle_fd).st_mode):
        os.close(handle_fd)
        return None
    return os.fdopen(handle_fd, "rb")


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
