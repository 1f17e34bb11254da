"""soccer.control: see docs/architecture.md."""
