"""Analysis of learned motions: trajectory and velocity metrics."""

from .metrics import velocity_rmse

__all__ = ["velocity_rmse"]
