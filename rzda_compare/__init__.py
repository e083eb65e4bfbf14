"""rzda-compare: detection and mitigation of robust zero-dynamics attacks, compared."""
__version__ = "0.1.0"
