"""gala-exp: GALA — geometry-aware latent action models for cross-embodiment VLA pretraining."""

__version__ = "0.1.0"
