# The AILP Teach service image: the API (with its browser UI) and the training workers (same
# image, different command).

# --- the service's Python side ------------------------------------------------------------
FROM python:3.11-slim-bookworm AS app
RUN apt-get update \
 && apt-get install -y --no-install-recommends libegl1 libosmesa6 libgl1 ffmpeg \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /app
# A CPU build of torch first (the default wheel index would pull a multi-GB CUDA build).
RUN pip install --no-cache-dir torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu
COPY pyproject.toml README.md ./
COPY backend ./backend
COPY storage ./storage
COPY teacher_ui ./teacher_ui
RUN pip install --no-cache-dir .

# --- the browser UI, typed against the service's own OpenAPI schema -------------------------
FROM app AS schema
COPY scripts/openapi.py ./scripts/openapi.py
RUN python scripts/openapi.py /app/openapi.json

FROM node:20-bookworm-slim AS ui
WORKDIR /ui
COPY frontend/package.json frontend/package-lock.json ./
RUN npm ci --no-audit --no-fund
COPY frontend/ ./
COPY --from=schema /app/openapi.json ./openapi.json
RUN npm run gen:api && npm run build

# --- the image ------------------------------------------------------------------------------
FROM app
COPY --from=ui /ui/dist /app/frontend/dist
ENV MUJOCO_GL=egl \
    DATA_DIR=/data \
    ARTIFACT_DIR=/data/artifacts \
    FRONTEND_DIR=/app/frontend/dist \
    HOST=0.0.0.0 \
    PORT=8000
VOLUME ["/data"]
EXPOSE 8000
CMD ["ailp", "serve"]
