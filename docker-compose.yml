# soccer-host as containers: the project's own Zenoh router plus one container per service,
# all from one image. Runs unchanged with Debian's `docker-compose` 1.29 and `docker compose` v2.
#
#   echo "SOCCER_API_TOKEN=$(openssl rand -hex 16)" > .env   # the web API needs a token here
#   docker-compose --profile sim up -d --build   # simulated robots + virtual camera
#   docker-compose --profile hw up -d --build    # serial radio + USB camera (README: devices)
#   (or `docker compose ...`; .ci/compose-e2e.sh runs the sim profile end to end)
#
# Every service runs `soccer-host <service>` (the image's entrypoint) with no further
# arguments and is configured through SOCCER_* variables, exactly as `soccer-host up` runs
# it on one machine. Set SOCCER_ROBOTS, SOCCER_DELAY_MS, ... in `.env` or the shell.
#
# Healthchecks are cheap: each service touches $SOCCER_HEALTH_FILE (set by the image) every
# 2 s from its own process while its Zenoh session is connected to the router (see
# soccer/fabric/health.py); the check is a shell `test` of the file's age, no Python.
#
# Restarts: a service that crashes or is killed from outside the engine (OOM killer,
# `kill -9` of its process) is restarted. `docker-compose kill` / `stop` are operator
# stops: the engine never restarts those, whatever the policy (measured on 20.10 with
# always, unless-stopped and on-failure); `docker-compose up -d` brings them back.

x-soccer: &soccer
  image: soccer-host:0.1.0  # built by the router service (one build, not one per service)
  restart: unless-stopped
  init: true
  depends_on:
    router:
      condition: service_healthy

x-health: &health
  test: ["CMD-SHELL", "test $$(( $$(date +%s) - $$(stat -c %Y \"$$SOCCER_HEALTH_FILE\" 2>/dev/null || echo 0) )) -lt 10"]
  interval: 5s
  timeout: 3s
  retries: 3
  start_period: 60s

x-env: &env
  SOCCER_CONNECT: '["tcp/router:7447"]'
  SOCCER_LOG_LEVEL: ${SOCCER_LOG_LEVEL:-INFO}

services:
  router:
    # `soccer-host router`: the Zenoh router in the project image, the eclipse-zenoh version
    # the services use. Other hosts' routers: SOCCER_ROUTER_CONNECT="tcp/OTHER:7447 ..."
    image: soccer-host:0.1.0
    build:
      context: .
      network: host  # RUN steps need the network (pip); nothing else is built in
    restart: unless-stopped
    init: true
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    environment:
      SOCCER_ROUTER_CONNECT: ${SOCCER_ROUTER_CONNECT:-}
      SOCCER_LOG_LEVEL: ${SOCCER_LOG_LEVEL:-INFO}
    ports:
      - "${SOCCER_ROUTER_BIND:-127.0.0.1}:${SOCCER_ROUTER_PORT:-7447}:7447"
    healthcheck:
      <<: *health
      start_period: 30s

  control:
    <<: *soccer
    command: ["control"]
    environment:
      <<: *env
      SOCCER_ROBOTS: ${SOCCER_CONTROL_ROBOTS:-0-2}
      SOCCER_DELAY_MS: ${SOCCER_DELAY_MS:-150}
      SOCCER_INSTANCE: "0"
    healthcheck: *health

  web:
    <<: *soccer
    command: ["web"]
    environment:
      <<: *env
      SOCCER_HOST: 0.0.0.0
      SOCCER_PORT: "8000"
      SOCCER_ROBOTS: ${SOCCER_ROBOTS:-3}
      SOCCER_DB: /data/goals.sqlite3
      # bound beyond loopback, so the API needs a token: passed through from the shell
      # or .env; without one web refuses to start (it never serves an open API)
      SOCCER_API_TOKEN:
    ports:
      - "${SOCCER_WEB_BIND:-127.0.0.1}:${SOCCER_WEB_PORT:-8000}:8000"
    volumes:
      - web-data:/data  # the goal database, kept across down/up (`down -v` deletes it)
    healthcheck: *health

  # --- profile sim: simbot (robots + virtual camera), radio over UDP, vision on frames
  simbot:
    <<: *soccer
    profiles: ["sim"]
    command: ["simbot"]
    environment:
      <<: *env
      SOCCER_ROBOTS: ${SOCCER_ROBOTS:-3}
      SOCCER_RADIO: udp://0.0.0.0:47300
      SOCCER_DELAY_MS: ${SOCCER_DELAY_MS:-150}
      SOCCER_CAMERA: "true"
      SOCCER_PATTERN: ${SOCCER_PATTERN:-project}  # marker pattern drawn (vision: the same)
      # Zenoh shared memory only helps subscribers on the same host and IPC namespace;
      # vision runs in another container, so frames go as plain bytes (and no warning)
      SOCCER_SHM: "false"
    healthcheck: *health

  radio-sim:
    <<: *soccer
    profiles: ["sim"]
    command: ["radio"]
    environment:
      <<: *env
      SOCCER_LINK: udp://simbot:47300
      SOCCER_TICK_MS: ${SOCCER_RADIO_TICK_MS:-16.667}  # keep-alive; commands go out on arrival
    healthcheck: *health

  vision-sim:
    <<: *soccer
    profiles: ["sim"]
    command: ["vision"]
    environment:
      <<: *env
      SOCCER_CAMERA: "0"
      SOCCER_SOURCE: zenoh
      SOCCER_PATTERN: ${SOCCER_PATTERN:-project}
    healthcheck: *health

  # --- profile hw: the real field (radio dongle on serial, a USB camera); README: "Containers"
  radio-hw:
    <<: *soccer
    profiles: ["hw"]
    command: ["radio"]
    environment:
      <<: *env
      SOCCER_LINK: serial:///dev/ttyUSB0?baud=${SOCCER_BAUD:-1000000}
      SOCCER_TICK_MS: ${SOCCER_RADIO_TICK_MS:-16.667}  # keep-alive; commands go out on arrival
    devices:
      # the host's dongle (e.g. /dev/serial/by-id/usb-...) appears as /dev/ttyUSB0 inside
      - "${SOCCER_RADIO_DEVICE:-/dev/ttyUSB0}:/dev/ttyUSB0"
    healthcheck: *health

  vision-hw:
    <<: *soccer
    profiles: ["hw"]
    command: ["vision"]
    environment:
      <<: *env
      SOCCER_CAMERA: "0"
      SOCCER_SOURCE: device:0
      SOCCER_PATTERN: ${SOCCER_PATTERN:-project}  # project | ssl2010 (docs/vision.md)
      # from `soccer-host vision calibrate-intrinsics` + `calibrate-field`, written to
      # ./calibration/camera.json on the host (README, "Containers"; docs/running.md)
      SOCCER_CALIBRATION: /calibration/camera.json
    devices:
      - "${SOCCER_CAMERA_DEVICE:-/dev/video0}:/dev/video0"
    volumes:
      # long syntax: a missing ./calibration is an error naming it, not an empty
      # root-owned directory made by the engine
      - type: bind
        source: ./calibration
        target: /calibration
        read_only: true
    healthcheck: *health

volumes:
  web-data:
