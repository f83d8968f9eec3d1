# navstudy: the API + scene, or a training worker (same image, other command).
#   docker build -t navstudy .                      CPU torch (the default)
#   docker build -t navstudy-gpu --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 .
# Configuration comes from NAVSTUDY_* variables only (see docker-compose.yml).
FROM python:3.11-slim-bookworm

ARG TORCH_INDEX=https://download.pytorch.org/whl/cpu
ENV PIP_NO_CACHE_DIR=1 PYTHONUNBUFFERED=1 PYTHONDONTWRITEBYTECODE=1

# torch first and pinned, from its own index: resolving it through the project would pull a
# multi-GB CUDA build into a CPU image.
RUN pip install --index-url "${TORCH_INDEX}" torch==2.13.0

WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY alembic ./alembic
COPY sim ./sim
COPY demos ./demos
COPY trainer ./trainer
COPY study ./study
COPY server ./server
# editable: the migrations are read from /app/alembic beside the package
RUN pip install -e ".[postgres,redis]"

RUN useradd --create-home --uid 10001 --user-group navstudy \
    && mkdir /data && chown navstudy:navstudy /data
USER navstudy
ENV NAVSTUDY_DATA_DIR=/data
VOLUME /data
EXPOSE 8000 8080

# liveness of the API (a worker service overrides this in docker-compose.yml)
HEALTHCHECK --interval=30s --timeout=5s --start-period=60s --retries=3 \
    CMD python -c "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=4)"

CMD ["navstudy", "serve", "--host", "0.0.0.0", "--port", "8000", "--workers", "0"]
