# The map service with its data in a named volume. From the repository root:
#   docker compose -f docker/compose.yaml up -d --build
#   docker compose -f docker/compose.yaml exec orchard orchard keys create --role manager
services:
  orchard:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: orchard-map
    ports:
      - "8080:8080"
    environment:
      ORCHARD_LOG_FORMAT: json
    volumes:
      - orchard-data:/data
    # Running stages get ORCHARD_SHUTDOWN_GRACE_SECS (20 s) to reach a checkpoint on SIGTERM.
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  orchard-data:
