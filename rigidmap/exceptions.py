"""Exceptions of the method's estimators."""

from __future__ import annotations

__all__ = ["NotFittedError"]


class NotFittedError(ValueError, AttributeError):
    """An estimator was used before ``fit`` (or ``load``): the message names the estimator.

    Derives from ``ValueError`` and ``AttributeError`` as scikit-learn's does, so code that caught
    either before keeps working.
    """

    @classmethod
    def of(cls, estimator: object) -> NotFittedError:
        name = type(estimator).__name__
        return cls(f"This {name} is not fitted yet; call fit(patterns) or load(path) first.")
