"""Shipped acceptance suites (``fume accept NAME``); README.md here describes the format."""
