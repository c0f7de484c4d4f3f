"""The ``bench`` command line and the benchmarks behind ``bench perf``."""
