"""Training: the one loop (loop.py), checkpoints and weight files (checkpoint.py), the train stages of every
model kind (fitting.py) and saved models (saved.py). Imports none of its modules: the serving path loads
saved.py and checkpoint.py without the training loop."""
