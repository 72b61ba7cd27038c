# ERS placement service image: API, workers and the committed datasets.
# Build from the repository root:  docker build -f docker/Dockerfile -t ers-placement .
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1

WORKDIR /app
COPY pyproject.toml README.md ./
COPY ers ./ers
COPY ers_cli ./ers_cli
COPY model_store ./model_store
COPY service ./service
COPY worker ./worker
RUN pip install .
# The committed datasets: first model, retraining (train + eval) and the empty-scene label.
COPY datasets ./datasets

RUN useradd --create-home --uid 10001 --shell /usr/sbin/nologin ers \
    && mkdir -p /data \
    && chown ers:ers /data
USER ers

ENV ERS_DATA_DIR=/data \
    ERS_DATASETS_DIR=/app/datasets \
    ERS_CACHE_DIR=/data/cache

VOLUME ["/data"]
EXPOSE 8000
# API only; workers run as their own containers (see compose.yaml). Without ERS_REDIS_URL
# this starts a private Redis and workers inside the container instead.
CMD ["ers-serve", "--host", "0.0.0.0", "--port", "8000", "--processes", "0"]
