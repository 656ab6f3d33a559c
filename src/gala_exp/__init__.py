"""gala-exp: GALA — geometry-aware latent action models for cross-embodiment VLA pretraining."""

from gala_exp import moved as _moved

__version__ = "0.1.0"

_moved.install()  # old module paths import from their new homes, with a warning (gala_exp.moved)
