"""``bench report serve`` serves regular files inside its folder and nothing else."""

from __future__ import annotations

import http.client
import threading

import pytest

from quadmimic.reports.serve import make_server


@pytest.fixture()
def served(tmp_path):
    """A report folder with a file, a subfolder, and links planted to files outside it."""
    outside = tmp_path / "outside"
    outside.mkdir()
    (outside / "secret.txt").write_text("not for the browser")
    folder = tmp_path / "report"
    (folder / "viewer").mkdir(parents=True)
    (folder / "report.html").write_text("<html>report</html>")
    (folder / "viewer" / "app.js").write_text("//")
    (folder / "leak.txt").symlink_to(outside / "secret.txt")
    (folder / "out").symlink_to(outside)
    server = make_server(folder, 0)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


def _get(port, path, method="GET"):
    connection = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    connection.request(method, path)
    response = connection.getresponse()
    body = response.read()
    connection.close()
    return response.status, body


def test_files_of_the_folder_are_served(served):
    assert _get(served, "/report.html") == (200, b"<html>report</html>")
    assert _get(served, "/viewer/app.js")[0] == 200
    assert _get(served, "/report.html?t=1")[0] == 200
    assert _get(served, "/report.html", "HEAD")[0] == 200
    assert _get(served, "/")[0] == 302  # to the report page, never a listing


@pytest.mark.parametrize(
    "path, status",
    [
        ("/leak.txt", 404),  # a link to a file outside
        ("/out/secret.txt", 404),  # through a linked folder
        ("/viewer/", 404),  # no listing
        ("/viewer", 404),
        ("/absent.html", 404),
        ("/%00", 400),
        ("/report.html%00.txt", 400),
        ("/../outside/secret.txt", 400),
        ("/%2e%2e/outside/secret.txt", 400),
        ("/viewer/..%2f..%2foutside/secret.txt", 400),
        ("/%ff%fe", 400),
        ("/a%5cb", 400),
    ],
)
def test_links_listings_and_bad_paths_get_a_status_not_a_file(served, path, status):
    code, body = _get(served, path)
    assert code == status and b"not for the browser" not in body
