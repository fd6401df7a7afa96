# GPU image of the inpaint worker. The PyPI torch wheel is the CUDA build and carries its
# CUDA runtime; the host supplies the driver (NVIDIA Container Toolkit).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    HF_HUB_OFFLINE=1 \
    NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=compute,utility

RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 libgl1 libglib2.0-0 \
 && rm -rf /var/lib/apt/lists/*

RUN pip install "torch==2.13.0"

WORKDIR /app
COPY shared shared
COPY services/reconstructor services/reconstructor
COPY services/inpainter services/inpainter
# The `g4splat worker inpaint` entry point lives in the reconstructor package (its CLI); the
# diffusion libraries come with the inpainter's `models` extra. Weights are mounted at
# $G4SPLAT_WEIGHTS_DIR/<backend>/, never downloaded.
RUN pip install setuptools wheel \
 && pip install --no-build-isolation \
      ./shared \
      "./services/reconstructor[service]" \
      "./services/inpainter[models]"

RUN useradd --create-home --uid 1000 g4splat && mkdir -p /data && chown g4splat /data
USER g4splat
VOLUME ["/data"]
CMD ["g4splat", "worker", "inpaint", "--pool", "prefork", "--concurrency", "1"]
