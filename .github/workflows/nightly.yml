# Every night: all experiments at the nightly preset, then the report, uploaded as an artifact.
name: nightly
on:
  schedule:
    - cron: "0 2 * * *"
  workflow_dispatch: {}
jobs:
  nightly:
    runs-on: ubuntu-latest
    timeout-minutes: 120
    # The PostgreSQL job queue's multi-process tests are nightly ones: a throwaway server.
    services:
      postgres:
        image: postgres:16
        env:
          POSTGRES_HOST_AUTH_METHOD: trust
        ports: ["5432:5432"]
        options: --health-cmd pg_isready --health-interval 2s --health-retries 30
    env:
      QUADMIMIC_TEST_POSTGRES: postgresql+psycopg://postgres@127.0.0.1:5432/postgres
      QUADMIMIC_HOME: ${{ github.workspace }}/.nightly_home
      PIP_DISABLE_PIP_VERSION_CHECK: "1"
      # The browser test's screenshot of the HTML report with a replay open.
      QUADMIMIC_ARTIFACTS: ${{ github.workspace }}/nightly_artifacts
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      # torch pinned first (the project caps it); a runner with a CPU-only wheel index can set
      # PIP_EXTRA_INDEX_URL in the repository's variables to skip the CUDA download.
      # The gpu extra: the device path's slow learning test runs on Warp's CPU device.
      - name: install
        run: pip install "torch==2.13.0" -e ".[dev,browser,gpu]"
      # The runner's preinstalled Chrome drives the browser test (never `playwright install`).
      # On every core, modules kept whole (their fixtures built once), in a random order
      # (pytest-randomly prints the seed: rerun that order with `--randomly-seed=N`).
      - name: tests, slow ones included
        run: QUADMIMIC_CHROMIUM="$(command -v google-chrome || command -v chromium)" pytest -n auto --dist loadscope
      # 2 workers: 19 min 17 s on a 2-core machine vs 28 min 53 s with 1, same results to the byte
      - name: every experiment at the nightly preset
        run: bench run all --preset nightly --workers 2
      - name: report
        run: bench report -o nightly_report --html
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: nightly-report
          path: |
            nightly_report/
            nightly_artifacts/
            ${{ env.QUADMIMIC_HOME }}/runs/*/metrics.csv
            ${{ env.QUADMIMIC_HOME }}/runs/*/eval/
