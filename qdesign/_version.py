"""The single place that holds qdesign's version."""

__version__ = "0.1.0"
