"""host.control package."""
