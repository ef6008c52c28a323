"""Controllers: state in, valve command [V] out (see :class:`.base.Controller`)."""

from .base import Controller

__all__ = ['Controller']
