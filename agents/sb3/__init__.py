"""The stable-baselines3 backend: algorithms from hyperparameters (`algorithms`), training
callbacks (`callbacks`), model files and checkpoints (`checkpoints`) and a trained model as an
evaluation policy (`policy`). stable_baselines3 and torch are imported only where used.
"""
