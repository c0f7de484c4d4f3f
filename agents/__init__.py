"""Training and evaluation (PPO, clip samplers, evaluation metrics): arrives with F4."""
