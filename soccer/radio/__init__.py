"""soccer.radio: see docs/architecture.md."""
