"""`python -m soccer.tools.cli` = `soccer-host`."""

from soccer.tools.cli import app

app()
