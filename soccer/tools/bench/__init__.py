"""soccer.tools.bench: see docs/architecture.md."""
