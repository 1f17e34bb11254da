"""soccer.tools: see docs/architecture.md."""
