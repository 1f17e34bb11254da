"""simbot package."""
