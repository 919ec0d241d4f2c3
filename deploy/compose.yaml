# Router + daemon + three simulated agents: `docker compose -f deploy/compose.yaml up`.
# Build the image first from the repository root:
#   docker build -t p2x -f - . <<'DOCKER'
#   FROM rust:1.95 AS build
#   WORKDIR /src
#   COPY . .
#   RUN cargo build --release --bin p2x
#   FROM debian:bookworm-slim
#   COPY --from=build /src/target/release/p2x /usr/local/bin/p2x
#   DOCKER
x-agent: &agent
  image: p2x
  depends_on: [router, daemon]
  volumes: ["./:/etc/p2x:ro"]
services:
  router:
    image: eclipse/zenoh:1.10.2
    command: ["-c", "/etc/p2x/zenoh-router.json5"]
    volumes: ["./:/etc/p2x:ro"]
  daemon:
    image: p2x
    depends_on: [router]
    volumes: ["./:/etc/p2x:ro", "p2x-state:/var/lib/p2x"]
    # the built-in office building as ground truth for scoring (simulation only)
    command: ["p2x", "daemon", "--fleet", "lab", "--transport", "zenoh", "--zenoh-config", "/etc/p2x/zenoh-compose.json5",
              "--expect-robots", "3", "--evaluate", "--out", "/var/lib/p2x/map.png", "--summary-json", "/var/lib/p2x/summary.json"]
  agent1:
    <<: *agent
    command: ["p2x", "agent", "--id", "1", "--fleet", "lab", "--transport", "zenoh", "--zenoh-config", "/etc/p2x/zenoh-compose.json5"]
  agent2:
    <<: *agent
    command: ["p2x", "agent", "--id", "2", "--fleet", "lab", "--transport", "zenoh", "--zenoh-config", "/etc/p2x/zenoh-compose.json5", "--start-cell", "79,40"]
  agent3:
    <<: *agent
    command: ["p2x", "agent", "--id", "3", "--fleet", "lab", "--transport", "zenoh", "--zenoh-config", "/etc/p2x/zenoh-compose.json5", "--start-cell", "81,40"]
volumes:
  p2x-state: {}
