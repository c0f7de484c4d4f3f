"""Experiment registry and runner (``bench run``): arrives with F5."""
