"""The paper's analyses as data, and the machinery that runs them: experiments and presets
(``catalog``, ``spec``), their cells (``cells``) worked off as a grid (``grid``) or an optuna
sweep (``sweep``, ``sweep_space``) in one job queue (``queue``)."""
