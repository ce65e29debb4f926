# One image for the server and the worker. It mirrors the README's first command:
# scripts/setup.sh (venv + install with constraints.txt), `gaitid db upgrade`, `gaitid serve`.
FROM python:3.11-slim-bookworm

RUN apt-get update \
 && apt-get install -y --no-install-recommends gcc g++ libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /srv/gaitid
COPY pyproject.toml constraints.txt README.md LICENSE ./
COPY core ./core
COPY app ./app
COPY web ./web
COPY migrations ./migrations
COPY scripts ./scripts
RUN bash scripts/setup.sh

ENV GAITID_HOST=0.0.0.0 \
    GAITID_PORT=8000 \
    GAITID_DATA_DIR=/var/lib/gaitid \
    PATH=/srv/gaitid/.venv/bin:$PATH
RUN useradd --system --home /var/lib/gaitid gaitid && mkdir -p /var/lib/gaitid && chown gaitid /var/lib/gaitid
USER gaitid
VOLUME /var/lib/gaitid
EXPOSE 8000

# `docker run IMAGE` serves (migrating first); `docker run IMAGE gaitid worker` runs a worker.
CMD ["sh", "-c", "gaitid db upgrade && exec gaitid serve"]
