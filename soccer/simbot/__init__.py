"""soccer.simbot: see docs/architecture.md."""
