"""Compensation: axis corrections that cancel the predicted volumetric error."""

from machtool.compensation.regular import CompensationResult, compensate, split_residual

__all__ = ["CompensationResult", "compensate", "split_residual"]
