# PostgreSQL, the API and N training workers sharing one artifact volume.
#   ADMIN_TOKEN=... docker compose up --scale worker=3
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: ailp
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-ailp}
      POSTGRES_DB: ailp
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U ailp -d ailp"]
      interval: 5s
      timeout: 5s
      retries: 10

  api:
    build: .
    command: ["ailp", "serve"]
    environment:
      DATABASE_URL: postgresql+psycopg://ailp:${POSTGRES_PASSWORD:-ailp}@db:5432/ailp
      ARTIFACT_DIR: /data/artifacts
      DATA_DIR: /data
      HOST: 0.0.0.0
      # Names the API answers to (400 for any other Host): add the server's name when it is
      # reached by one; keep 127.0.0.1, which the tele-operation viewers use.
      ALLOWED_HOSTS: ${ALLOWED_HOSTS:-127.0.0.1,localhost}
      PORT: "8000"
      WORKERS: "0"
      ADMIN_TOKEN: ${ADMIN_TOKEN:-}
      LEASE_SECONDS: "300"
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - artifacts:/data
    depends_on:
      db:
        condition: service_healthy

  worker:
    build: .
    command: ["ailp", "worker"]
    deploy:
      replicas: ${WORKERS:-1}
    environment:
      DATABASE_URL: postgresql+psycopg://ailp:${POSTGRES_PASSWORD:-ailp}@db:5432/ailp
      ARTIFACT_DIR: /data/artifacts
      DATA_DIR: /data
      MUJOCO_GL: egl
      WORKER_THREADS: "0"  # chosen from the load: 2 while the machine is otherwise idle, else 1
      HEARTBEAT_SECONDS: "2"
      STALE_AFTER_SECONDS: "60"
    volumes:
      - artifacts:/data
    depends_on:
      db:
        condition: service_healthy

volumes:
  pgdata:
  artifacts:
