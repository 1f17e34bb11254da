"""soccer: see docs/architecture.md."""
