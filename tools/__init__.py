"""User-facing tools: the demo run, scoring of estimates against truth, benchmarks (``fume`` command)."""
