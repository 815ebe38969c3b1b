# The AILP Teach service image: the API and the training workers (same image, different command).
FROM python:3.11-slim-bookworm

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

ENV MUJOCO_GL=egl \
    DATA_DIR=/data \
    ARTIFACT_DIR=/data/artifacts \
    HOST=0.0.0.0 \
    PORT=8000
VOLUME ["/data"]
EXPOSE 8000
CMD ["ailp", "serve"]
