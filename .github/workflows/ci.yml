# On every push and pull request: README's test command (as .ci/run runs it) on Python 3.11
# and 3.12, the documentation build, and the wheel: built, installed into a fresh venv, run.
# The nightly workflow (nightly.yml) adds the slow tests and the nightly preset.
name: ci
on:
  push:
  pull_request:
jobs:
  tests:
    runs-on: ubuntu-latest
    timeout-minutes: 60
    strategy:
      fail-fast: false
      matrix:
        python-version: ["3.11", "3.12"]
    # The job-queue tests' PostgreSQL server (.ci/run starts its own with .ci/postgres.sh).
    services:
      postgres:
        image: postgres:16
        env:
          POSTGRES_HOST_AUTH_METHOD: trust
        ports: ["5432:5432"]
        options: >-
          --health-cmd pg_isready --health-interval 5s --health-timeout 5s --health-retries 10
    env:
      PIP_DISABLE_PIP_VERSION_CHECK: "1"
      QUADMIMIC_HOME: ${{ github.workspace }}/.ci_home
      QUADMIMIC_ARTIFACTS: ${{ github.workspace }}/.ci_artifacts
      QUADMIMIC_TEST_POSTGRES: postgresql+psycopg://postgres@127.0.0.1:5432/postgres
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: ${{ matrix.python-version }}
      # The runner's preinstalled Chrome drives the browser test (never `playwright install`).
      - name: browser for the HTML report's browser test
        run: echo "QUADMIMIC_CHROMIUM=$(command -v google-chrome || command -v chromium)" >> "$GITHUB_ENV"
      # README's test command, character for character (tests/test_docs.py checks it is).
      - name: README's test command
        run: python3 -m venv .venv && . .venv/bin/activate && pip install -q --no-compile "torch==2.13.0" -e ".[dev,browser]" && ruff check . && pytest -m "not slow" -n auto --dist loadscope
      - name: documentation site
        run: . .venv/bin/activate && pip install -q -e ".[docs]" && NO_MKDOCS_2_WARNING=1 mkdocs build --strict
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: ci-artifacts-${{ matrix.python-version }}
          path: .ci_artifacts/
          if-no-files-found: ignore

  wheel:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    env:
      PIP_DISABLE_PIP_VERSION_CHECK: "1"
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - name: build the sdist and the wheel
        run: pip install build && python -m build
      - name: list the wheel
        run: python -m zipfile -l dist/*.whl
      # Outside the checkout, so the installed package (not the tree) answers; torch pinned
      # first as in README.
      - name: install the wheel into a fresh venv and run it
        run: |
          python -m venv /tmp/wheel-venv
          /tmp/wheel-venv/bin/pip install -q "torch==2.13.0" dist/*.whl
          cd /tmp && QUADMIMIC_HOME=/tmp/wheel-home /tmp/wheel-venv/bin/bench info
          /tmp/wheel-venv/bin/python -c "from importlib.resources import files; print(len(files('quadmimic.reports').joinpath('html_static', 'report.css').read_text()), 'bytes of report.css')"
