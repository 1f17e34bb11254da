"""soccer.web: see docs/architecture.md."""
