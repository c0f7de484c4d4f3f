"""A run's own JSON files (status, final evaluation) of the wrong shape are a RunError naming
the file, not an AttributeError in whoever reads a key of them."""

from __future__ import annotations

import pytest

from quadmimic.agents.run_dir import RunDirectory, RunError


@pytest.mark.parametrize("text", ["[1]", "{not json", '"finished"'])
def test_a_status_or_final_eval_that_is_not_an_object(tmp_path, text):
    run = RunDirectory(tmp_path / "run")
    (run.eval_dir).mkdir(parents=True)
    (run.path / "status.json").write_text(text)
    run.eval_path("final").write_text(text)
    with pytest.raises(RunError, match=r"status\.json"):
        run.is_finished()
    with pytest.raises(RunError, match=r"final\.json"):
        run.final_eval()
