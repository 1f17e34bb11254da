# soccer-host as containers: one service per process around the official Zenoh router.
#
#   echo "SOCCER_API_TOKEN=$(openssl rand -hex 16)" > .env   # the web API needs a token here
#   docker compose --profile sim up --build    # simulated robots + virtual camera
#   docker compose --profile hw up --build     # serial radio on /dev/ttyUSB0, camera /dev/video0
#
# Every service runs `python -m soccer.tools.cli <service>` (the image's entrypoint) with no
# further arguments and is configured through SOCCER_* variables, exactly as
# `soccer-host up` runs it on one machine. Set SOCCER_ROBOTS, SOCCER_DELAY_MS, ... in
# `.env` or the shell. Healthchecks ask Zenoh whether the service's liveliness token
# (soccer/alive/<service>/<instance>) is up.

x-soccer: &soccer
  image: soccer-host:0.1.0
  build: .
  restart: unless-stopped
  init: true
  depends_on:
    router:
      condition: service_healthy

x-health: &health
  interval: 10s
  timeout: 8s
  retries: 3
  start_period: 30s

x-env: &env
  SOCCER_CONNECT: '["tcp/router:7447"]'
  SOCCER_LOG_LEVEL: ${SOCCER_LOG_LEVEL:-INFO}

services:
  router:
    # pinned to the eclipse-zenoh Python package the services use (1.10.2)
    image: eclipse/zenoh:1.10.2
    restart: unless-stopped
    command: ["--listen", "tcp/0.0.0.0:7447", "--no-multicast-scouting", "--rest-http-port", "8000"]
    ports:
      - "${SOCCER_ROUTER_BIND:-127.0.0.1}:7447:7447"
    healthcheck:
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:8000/@/*/router"]
      <<: *health
      start_period: 5s

  control:
    <<: *soccer
    command: ["control"]
    environment:
      <<: *env
      SOCCER_ROBOTS: ${SOCCER_CONTROL_ROBOTS:-0-2}
      SOCCER_DELAY_MS: ${SOCCER_DELAY_MS:-150}
      SOCCER_INSTANCE: "0"
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "control", "--instance", "0"]
      <<: *health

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
      - web-data:/data
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "web", "--instance", "0"]
      <<: *health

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
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "simbot", "--instance", "0"]
      <<: *health

  radio-sim:
    <<: *soccer
    profiles: ["sim"]
    command: ["radio"]
    environment:
      <<: *env
      SOCCER_LINK: udp://simbot:47300
      SOCCER_TICK_MS: ${SOCCER_RADIO_TICK_MS:-16.667}  # keep-alive; commands go out on arrival
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "radio", "--instance", "0"]
      <<: *health

  vision-sim:
    <<: *soccer
    profiles: ["sim"]
    command: ["vision"]
    environment:
      <<: *env
      SOCCER_CAMERA: "0"
      SOCCER_SOURCE: zenoh
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "vision", "--instance", "0"]
      <<: *health

  # --- profile hw: the real field (radio dongle on serial, a USB camera)
  radio-hw:
    <<: *soccer
    profiles: ["hw"]
    command: ["radio"]
    environment:
      <<: *env
      SOCCER_LINK: serial:///dev/ttyUSB0?baud=${SOCCER_BAUD:-1000000}
      SOCCER_TICK_MS: ${SOCCER_RADIO_TICK_MS:-16.667}  # keep-alive; commands go out on arrival
    devices:
      - "${SOCCER_RADIO_DEVICE:-/dev/ttyUSB0}:/dev/ttyUSB0"
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "radio", "--instance", "0"]
      <<: *health

  vision-hw:
    <<: *soccer
    profiles: ["hw"]
    command: ["vision"]
    environment:
      <<: *env
      SOCCER_CAMERA: "0"
      SOCCER_SOURCE: device:0
      # from `soccer-host vision calibrate-intrinsics` + `calibrate-field` (see docs/running.md)
      SOCCER_CALIBRATION: /calibration/camera.json
    devices:
      - "${SOCCER_CAMERA_DEVICE:-/dev/video0}:/dev/video0"
    volumes:
      - ./calibration:/calibration:ro
    healthcheck:
      test: ["CMD", "python", "-m", "soccer.tools.cli", "health", "--service", "vision", "--instance", "0"]
      <<: *health

volumes:
  web-data:
