"""soccer.kernel: see docs/architecture.md."""
