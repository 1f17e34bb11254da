"""soccer.vision: see docs/architecture.md."""
