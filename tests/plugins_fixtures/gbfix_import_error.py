"""A plugin module with a typo in an import: importing it raises ImportError."""

from gesturebench.interfaces import Encodr  # noqa: F401 - the mistake under test

BrokenEncoder = None
