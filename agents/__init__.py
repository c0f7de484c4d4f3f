"""Training and evaluation: the SB3 adapter, PPO, the trainer, evaluation, checkpoints and
the run directory. Writes data only (run directories); reports and recordings read it."""
