"""Rerun's web viewer, copied from the installed ``rerun-sdk`` into a report folder.

The viewer that ``rerun --serve-web`` hosts (its page, the wasm-bindgen script and the
~49 MB ``re_viewer_bg.wasm``) is compiled into the ``rerun-sdk`` wheel, not shipped as files,
and no registry package of the same version ships them as files (``rerun-notebook`` stops at
0.41, npm's ``@rerun-io/web-viewer`` at 0.33; a recording opens only in its own version's
viewer). So the files are taken from the SDK's own web-viewer server, started on a free
127.0.0.1 port of this process: nothing comes from the network, and the viewer always matches
the SDK that wrote the recordings.
"""

from __future__ import annotations

import socket
import urllib.request
from pathlib import Path

from quadmimic.assets.storage import write_atomic

# What the viewer's index.html loads (the icons and the offline service worker included).
FILES = ("index.html", "re_viewer.js", "re_viewer_bg.wasm", "sw.js", "favicon.ico",
         "apple-touch-icon.png")  # fmt: skip
STAMP = "RERUN_VERSION"


def rerun_version() -> str:
    import rerun

    return rerun.__version__


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def is_current(folder: Path) -> bool:
    """Whether ``folder`` holds every viewer file of the installed SDK's version."""
    stamp = folder / STAMP
    return (
        stamp.exists()
        and stamp.read_text().strip() == rerun_version()
        and all((folder / name).is_file() for name in FILES)
    )


def copy_viewer(folder: Path | str) -> Path:
    """Put the installed SDK's web viewer into ``folder`` (kept if already current).

    The SDK's server keeps running until this process exits (it has no stop call); it only
    answers on 127.0.0.1.
    """
    folder = Path(folder)
    if is_current(folder):
        return folder
    import rerun

    port = _free_port()
    rerun.serve_web_viewer(web_port=port, open_browser=False)
    for name in FILES:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/{name}", timeout=60) as response:
            write_atomic(folder / name, response.read())
    write_atomic(folder / STAMP, rerun_version() + "\n")
    return folder


def folder_size(folder: Path | str) -> int:
    """Bytes of the viewer files in ``folder``."""
    return sum((Path(folder) / name).stat().st_size for name in FILES)
