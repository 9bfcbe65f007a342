# roverpath: one image for the API, the workers and the viewer (docker-compose.yml picks the
# command). rasterio and numba come as wheels with their native libraries, so a slim Python
# image is enough.
#
# Layers, slowest-changing first: the pinned dependencies (requirements/image.lock, made by
# `make lock`) before any code, so a code change rebuilds only the last layers; then the
# package itself without dependencies; then the numba kernels compiled once into the image's
# cache, so no container compiles on its first job.
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    NUMBA_CACHE_DIR=/opt/numba-cache

WORKDIR /app
COPY requirements/image.lock requirements/image.lock
RUN pip install --no-deps -r requirements/image.lock

COPY pyproject.toml README.md ./
COPY backend ./backend
COPY frontend ./frontend
RUN pip install --no-deps '.[server,viewer]' \
    && useradd --create-home --uid 10001 roverpath \
    && roverpath plan --plan-only > /dev/null \
    && roverpath wheel > /dev/null \
    && chown -R roverpath /opt/numba-cache

USER roverpath
EXPOSE 8000 8080
HEALTHCHECK --interval=10s --timeout=5s --start-period=20s --retries=3 \
    CMD ["roverpath", "health", "api"]
CMD ["roverpath", "serve", "--host", "0.0.0.0", "--port", "8000"]
