"""Snell's benchmark harness (tests/bench/README.md): `make bench` runs bench.py."""
