"""freefree numerical core: ERD transformation, pendulum-mode control and eigen solves.

Pure numpy/scipy; no web or queue imports. See docs/method.md for the method and notation.
"""
__version__ = "0.1.0"
