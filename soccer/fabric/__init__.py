"""soccer.fabric: see docs/architecture.md."""
