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


@pytest.mark.parametrize(
    "text", ['{"a":' * 5000 + "1" + "}" * 5000, "{", "[1]"], ids=["deep", "torn", "list"]
)
def test_a_damaged_config_json_is_a_run_error_naming_it(tmp_path, text):
    from quadmimic.agents.run_dir import RunDirectory, RunError

    run = RunDirectory(tmp_path / "run")
    run.path.mkdir()
    run.config_path.write_text(text)
    with pytest.raises(RunError, match=r"config\.json"):
        run.load_config()
