"""Studies: figures and parameter studies built on the public API (not imported by the library)."""
