"""SLIDE-PM: slope failure -> mud flow propagation -> building damage, on FreeFEM."""
__version__ = "0.1.0"
