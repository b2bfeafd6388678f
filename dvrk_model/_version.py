"""The package version (one place; ``dvrk_model.__version__`` re-exports it)."""

__version__ = "0.1.0"
