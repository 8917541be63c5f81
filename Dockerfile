# rpdmp studio: the API, the browser pages, the simulation and the 3D viewer in one image.
#
#   docker build -t rpdmp-studio .
#   docker run --rm -p 8000:8000 -e RPDMP_TOKEN=change-me \
#       -v rpdmp-recordings:/data/recordings rpdmp-studio
#
# The server binds 0.0.0.0 inside the container, so it refuses to start without RPDMP_TOKEN;
# scripts send "Authorization: Bearer <token>", the page signs in for a session cookie. One
# port: 8000 serves the API, the pages and the 3D viewer (/viewer/); viser itself binds
# 127.0.0.1:8080 inside the container (RPDMP_VISER_PORT) and is not published. Add the names
# the studio is reached by to RPDMP_ALLOWED_HOSTS when it is not bound to a wildcard address.
# Demonstrations, models and the collaboration table live on the /data/recordings volume.

# ---- build: wheels for everything (a compiler is at hand for any dependency without one)
FROM python:3.11-slim AS build
RUN apt-get update \
    && apt-get install -y --no-install-recommends build-essential \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY pyproject.toml README.md ./
COPY rpdmp ./rpdmp
COPY app ./app
RUN pip wheel --no-cache-dir --wheel-dir /wheels ".[app]"

# ---- runtime
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    OPENBLAS_NUM_THREADS=1 \
    RPDMP_DATA_DIR=/data/recordings \
    RPDMP_HOST=0.0.0.0 \
    RPDMP_PORT=8000 \
    RPDMP_VISER_PORT=8080 \
    RPDMP_MAX_UPLOAD_MB=256 \
    RPDMP_STATIC_DIR=/srv/rpdmp/static
RUN useradd --create-home --uid 1000 rpdmp \
    && mkdir -p /data/recordings \
    && chown -R rpdmp:rpdmp /data
WORKDIR /srv/rpdmp
COPY --from=build /wheels /wheels
RUN pip install --no-cache-dir --no-index --find-links /wheels "rpdmp[app]" && rm -rf /wheels
COPY static /srv/rpdmp/static
USER rpdmp
VOLUME ["/data/recordings"]
EXPOSE 8000
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s \
    CMD python -c "import os, urllib.request; urllib.request.urlopen(f'http://127.0.0.1:{os.environ[\"RPDMP_PORT\"]}/api/health', timeout=4)"
# Host, port, data folder, token and upload limit come from the RPDMP_* environment.
CMD ["rpdmp", "serve", "--host", "0.0.0.0"]
