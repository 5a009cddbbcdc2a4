"""cpgbench: hand-designed CPG controllers and learned CPG-like policies on the same robots and metrics."""

__version__ = "0.1.0"
