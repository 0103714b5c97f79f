# forcegrasp REST service, CPU image: the API (and, by default, one local worker process).
#
#   docker build -f deploy/Dockerfile -t forcegrasp:cpu .
#   docker run -p 8000:8000 -v forcegrasp-data:/data forcegrasp:cpu
#
# The install step is deploy/install.sh, the same script tests/test_deploy_install.py runs in a
# clean virtualenv, and deploy/build-local.sh builds this file and runs the image (buildah, no Docker
# engine). See deploy/DEPLOY.md for configuration, scaling workers and GPU images.

# Any Debian bookworm with Python 3.11 and its venv module. deploy/build-local.sh passes a base it
# makes with debootstrap (no image registry is reachable there).
ARG BASE=python:3.11-slim-bookworm
FROM ${BASE}

ARG TORCH_SPEC=torch==2.13.0
# Where torch comes from: pip arguments of the torch step alone. The default is torch's CPU wheel
# index (PyPI's Linux torch pulls in the CUDA libraries, gigabytes). build-local.sh passes
# "--find-links DIR" with the CPU wheel in DIR, mounted into the build.
ARG TORCH_PIP_ARGS="--index-url https://download.pytorch.org/whl/cpu"
# Extra pip arguments of both steps (e.g. --index-url of a PyPI mirror). build-local.sh passes
# "--no-index --find-links DIR": a wheelhouse it fills from PyPI beforehand, mounted into the build.
ARG PIP_ARGS=""

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    FORCEGRASP_DATA_DIR=/data \
    FORCEGRASP_TORCH_THREADS=1 \
    PATH=/opt/forcegrasp/bin:$PATH

# libgl/libglib: pybullet, mujoco and trimesh's optional renderers load them at import.
RUN apt-get update \
 && apt-get install -y --no-install-recommends libgl1 libglib2.0-0 libgomp1 \
 && rm -rf /var/lib/apt/lists/*

WORKDIR /src
COPY pyproject.toml README.md ./
COPY forcegrasp ./forcegrasp
COPY model ./model
COPY service ./service
COPY clients ./clients
COPY deploy/install.sh ./deploy/install.sh
# The shipped checkpoints and the hand model are package data: they go into the venv with the wheel.
RUN TORCH_SPEC="$TORCH_SPEC" TORCH_PIP_ARGS="$TORCH_PIP_ARGS" PIP_ARGS="$PIP_ARGS" \
    sh deploy/install.sh /opt/forcegrasp /src \
 && rm -rf /src

RUN useradd --system --uid 10001 --home-dir /data --shell /usr/sbin/nologin forcegrasp \
 && mkdir -p /data && chown forcegrasp:forcegrasp /data
USER forcegrasp
WORKDIR /data
VOLUME ["/data"]
EXPOSE 8000

HEALTHCHECK --interval=15s --timeout=5s --start-period=60s --retries=3 \
  CMD ["python", "-c", "import sys, urllib.request; sys.exit(0 if urllib.request.urlopen('http://127.0.0.1:8000/v1/health', timeout=4).status == 200 else 1)"]

ENTRYPOINT ["forcegrasp"]
CMD ["serve", "--host", "0.0.0.0", "--port", "8000"]
