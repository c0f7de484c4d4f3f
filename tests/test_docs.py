"""README stays a front page, its test command is the one CI runs, and the CLI reference is
generated from the parsers (so it lists every command and option there is)."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

import pytest

from quadmimic.benchmark.cli import build_parser
from quadmimic.benchmark.cli_reference import markdown, walk

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text()


def bash_blocks(text: str) -> list[str]:
    return [block.strip() for block in re.findall(r"```bash\n(.*?)```", text, flags=re.S)]


def readme_test_command() -> str:
    return bash_blocks(README)[1]


def test_readme_is_a_front_page():
    assert len(README.splitlines()) <= 200


def test_readme_starts_with_the_two_commands():
    first, second = bash_blocks(README)[:2]
    assert first.startswith("python3 -m venv .venv && ")
    assert first.endswith("bench run friction_sweep --preset smoke && bench report")
    assert "pytest" in second and "ruff check ." in second
    # Nothing but the title and the introduction before them.
    assert README.index("```bash") < README.index("\n## ")


def test_the_ci_workflow_runs_readme_s_test_command():
    workflow = (ROOT / ".github" / "workflows" / "ci.yml").read_text()
    runs = [m.strip() for m in re.findall(r"^\s*run: (.+)$", workflow, flags=re.M)]
    assert readme_test_command() in runs


def test_ci_run_runs_readme_s_test_command():
    lines = (ROOT / ".ci" / "run").read_text().splitlines()
    assert any(line.startswith(readme_test_command() + " ||") for line in lines)


def test_the_workflow_covers_both_pythons_pushes_and_pull_requests():
    workflow = (ROOT / ".github" / "workflows" / "ci.yml").read_text()
    assert re.search(r"^  push:", workflow, flags=re.M)
    assert re.search(r"^  pull_request:", workflow, flags=re.M)
    assert '"3.11"' in workflow and '"3.12"' in workflow
    assert "python -m build" in workflow and "bench info" in workflow


def test_every_page_of_the_docs_is_in_the_nav():
    config = (ROOT / "mkdocs.yml").read_text()
    named = set(re.findall(r"^  - [^:]+: (\S+\.md)$", config, flags=re.M))
    pages = {p.name for p in (ROOT / "docs").glob("*.md")}
    assert pages <= named  # cli.md is generated at build time, so only named
    assert "cli.md" in named


def _options(parser: argparse.ArgumentParser) -> list[str]:
    return [s for action in parser._actions for s in action.option_strings]


def test_the_cli_reference_has_every_command_and_option():
    parser = build_parser()
    page = markdown(parser)
    progs = [sub.prog for sub, _ in walk(parser)]
    assert {"bench", "bench info", "bench run", "bench perf env"} <= set(progs)
    sections = page.split("\n```text\n")[1:]
    assert len(sections) == len(progs)
    for sub, _ in walk(parser):
        heading = f"`{sub.prog}`\n"
        assert heading in page, sub.prog
        text = page[page.index(heading) :].split("```", 2)[1]
        for option in _options(sub):
            assert option in text, (sub.prog, option)


@pytest.mark.parametrize("name", ["-q", "--quiet", "-v", "--verbose", "--debug"])
def test_the_global_flags_are_documented(name):
    assert name in markdown().split("## `bench info`")[0]


def _slug(heading: str) -> str:
    """The anchor MkDocs' toc extension gives a heading (its default slugify)."""
    text = re.sub(r"[`*]", "", heading).strip().lower()
    text = re.sub(r"[^\w\s-]", "", text)
    return re.sub(r"[-\s]+", "-", text).strip("-")


def test_readme_links_point_at_files_and_headings_that_exist():
    for target in re.findall(r"\]\(([^)\s]+)\)", README):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        file = ROOT / path
        assert file.exists(), target
        if anchor:
            headings = re.findall(r"^#+ (.+)$", file.read_text(), flags=re.M)
            assert anchor in {_slug(h) for h in headings}, target
