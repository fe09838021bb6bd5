"""Built-in learners."""

from .ssfbem import SSFBeM

__all__ = ["SSFBeM"]
