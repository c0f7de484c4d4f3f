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
    env:
      QUADMIMIC_HOME: ${{ github.workspace }}/.nightly_home
      PIP_DISABLE_PIP_VERSION_CHECK: "1"
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      # torch pinned first (the project caps it); a runner with a CPU-only wheel index can set
      # PIP_EXTRA_INDEX_URL in the repository's variables to skip the CUDA download.
      - name: install
        run: pip install "torch==2.13.0" -e ".[dev]"
      - name: tests, slow ones included
        run: pytest
      # 2 workers: 19 min 17 s on a 2-core machine vs 28 min 53 s with 1, same results to the byte
      - name: every experiment at the nightly preset
        run: bench run all --preset nightly --workers 2
      - name: report
        run: bench report -o nightly_report
      - uses: actions/upload-artifact@v4
        if: always()
        with:
          name: nightly-report
          path: |
            nightly_report/
            ${{ env.QUADMIMIC_HOME }}/runs/*/metrics.csv
            ${{ env.QUADMIMIC_HOME }}/runs/*/eval/
