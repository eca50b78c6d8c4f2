"""The toolkit's version: one source, read by the package metadata and by every generated file's header."""

__version__ = "0.2.0"
