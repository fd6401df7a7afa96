# The service's images, one file for both so that they share their layers:
#   --target reconstructor   the API and the reconstruct worker (CPU), `g4splat serve|worker reconstruct`
#   --target inpainter       the inpaint worker with the diffusion libraries, `g4splat worker inpaint`
#
# Build arguments (the defaults build anywhere with network access to the package indexes):
#   BASE_IMAGE       a Debian-based image with python3.11 and its venv module (python:3.11-slim);
#                    the compose tests pass a local debootstrap image
#   LOCAL_FILES      a folder of the build context that may hold a torch wheel (torch then comes
#                    from it, offline) and a CA bundle for pip (deploy/docker/local/README.md)
#   TORCH_INDEX_URL  else the index torch comes from: the CPU index for the reconstructor; PyPI's
#                    default build (CUDA) for a GPU inpainter
# Weights are never downloaded: mount them at $G4SPLAT_WEIGHTS_DIR/<backend>/.
ARG BASE_IMAGE=python:3.11-slim

FROM ${BASE_IMAGE} AS base
ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PIP_ROOT_USER_ACTION=ignore \
    HF_HUB_OFFLINE=1 \
    VIRTUAL_ENV=/opt/venv \
    PATH=/opt/venv/bin:$PATH \
    G4SPLAT_EXTENSIONS_DIR=/opt/g4splat/torch_extensions
ARG LOCAL_FILES=deploy/docker/local
COPY ${LOCAL_FILES} /tmp/local
# g++ and the Python headers: torch builds the native CPU rasterizer with them (at image build
# time below; again at run time only on a CPU whose flags differ).
RUN if [ -f /tmp/local/ca-bundle.crt ]; then \
      cp /tmp/local/ca-bundle.crt /etc/pip-ca-bundle.crt && printf '[global]\ncert = /etc/pip-ca-bundle.crt\n' > /etc/pip.conf; \
    fi \
 && apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 libusb-1.0-0 libgl1 libglib2.0-0 g++ \
 && { python3 -c 'import os, sys, sysconfig; sys.exit(not os.path.exists(sysconfig.get_paths()["include"] + "/Python.h"))' \
      || apt-get install -y --no-install-recommends python3-dev; } \
 && rm -rf /var/lib/apt/lists/* \
 && python3 -m venv /opt/venv \
 && pip install --no-cache-dir --upgrade pip "setuptools>=64" wheel

# torch first and pinned: an unpinned or default-index torch is a multi-GB CUDA build. From a
# local wheel, only torch is offline: its small dependencies come from the index.
ARG TORCH_INDEX_URL=https://download.pytorch.org/whl/cpu
RUN if ls /tmp/local/torch-*.whl >/dev/null 2>&1; then \
      pip install --no-cache-dir /tmp/local/torch-2.13.0*.whl; \
    else \
      pip install --no-cache-dir --index-url "$TORCH_INDEX_URL" "torch==2.13.0"; \
    fi

# The projects' third-party dependencies, from their pyproject files alone, so that this
# layer is rebuilt only when a dependency changes, not with every source edit.
WORKDIR /app
COPY shared/pyproject.toml shared/
COPY services/reconstructor/pyproject.toml services/reconstructor/
COPY services/inpainter/pyproject.toml services/inpainter/
RUN mkdir -p shared/src services/reconstructor/src services/inpainter/src \
 && pip install --no-cache-dir --no-build-isolation ./shared "./services/reconstructor[service]" ./services/inpainter

FROM base AS reconstructor
RUN pip install --no-cache-dir --no-build-isolation "./services/reconstructor[geometry]"
COPY shared shared
COPY services/reconstructor services/reconstructor
COPY services/inpainter services/inpainter
# No build isolation, so that no package resolves a torch of its own.
RUN pip install --no-cache-dir --no-build-isolation --no-deps --force-reinstall \
      ./shared ./services/reconstructor ./services/inpainter \
 && python -m g4splat.render.cpu_backend --build \
 && useradd --create-home --uid 1000 g4splat && mkdir -p /data && chown -R g4splat /data /opt/g4splat
USER g4splat
VOLUME ["/data"]
EXPOSE 8000
CMD ["g4splat", "serve"]

FROM base AS inpainter
ENV NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility
RUN pip install --no-cache-dir --no-build-isolation "./services/inpainter[models]"
COPY shared shared
COPY services/reconstructor services/reconstructor
COPY services/inpainter services/inpainter
RUN pip install --no-cache-dir --no-build-isolation --no-deps --force-reinstall \
      ./shared ./services/reconstructor ./services/inpainter \
 && useradd --create-home --uid 1000 g4splat && mkdir -p /data && chown -R g4splat /data
USER g4splat
VOLUME ["/data"]
CMD ["g4splat", "worker", "inpaint", "--pool", "prefork", "--concurrency", "1"]
