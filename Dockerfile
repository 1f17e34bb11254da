# One image for every soccer-host service; docker-compose.yml picks the service by command.
#   docker build -t soccer-host .
#   docker run --rm soccer-host --help
FROM python:3.11-slim

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

# libglib: OpenCV's video capture; the rest of the wheels are self-contained
RUN apt-get update \
 && apt-get install -y --no-install-recommends libglib2.0-0 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /app
COPY pyproject.toml README.md ./
COPY soccer ./soccer
RUN pip install .

# an unprivileged user that may open serial radios and cameras
RUN useradd --create-home --groups dialout,video soccer \
 && mkdir -p /data && chown soccer /data
USER soccer
VOLUME ["/data"]

ENTRYPOINT ["python", "-m", "soccer.tools.cli"]
CMD ["--help"]
