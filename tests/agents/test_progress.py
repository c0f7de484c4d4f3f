"""The training bar: drawn on a terminal (or when asked), silent in logs and pipes."""

from __future__ import annotations

import io

from quadmimic.agents.progress import Progress


def test_bar_shows_iterations_and_the_callers_text_when_enabled():
    stream = io.StringIO()
    bar = Progress(10, start=2, stream=stream, enabled=True)
    bar.update(5, "reward 12.5  4000 steps/s")
    bar.close()
    out = stream.getvalue()
    assert "5/10" in out and "reward 12.5" in out


def test_no_bar_on_a_stream_that_is_not_a_terminal():
    stream = io.StringIO()
    bar = Progress(10, stream=stream)
    assert not bar.enabled
    bar.update(5, "reward 1")
    bar.close()
    assert stream.getvalue() == ""


def test_the_label_names_what_is_counted():
    stream = io.StringIO()
    bar = Progress(5, stream=stream, enabled=True, label="smoke clips")
    bar.update(5)
    bar.close()
    assert "smoke clips" in stream.getvalue() and "5/5" in stream.getvalue()
