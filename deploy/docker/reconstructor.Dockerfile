# CPU image of the API and the reconstruct worker (the same image, different commands).
FROM python:3.11-slim

ENV PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    HF_HUB_OFFLINE=1

RUN apt-get update \
 && apt-get install -y --no-install-recommends libgomp1 libusb-1.0-0 libgl1 libglib2.0-0 g++ \
 && rm -rf /var/lib/apt/lists/*

# torch first, from the CPU index: an unpinned or default-index torch is a multi-GB CUDA build.
RUN pip install "torch==2.13.0" --index-url https://download.pytorch.org/whl/cpu

WORKDIR /app
COPY shared shared
COPY services/reconstructor services/reconstructor
COPY services/inpainter services/inpainter
# No build isolation, so that no package resolves a torch of its own.
RUN pip install setuptools wheel \
 && pip install --no-build-isolation \
      ./shared \
      "./services/reconstructor[geometry,service]" \
      ./services/inpainter

RUN useradd --create-home --uid 1000 g4splat && mkdir -p /data && chown g4splat /data
USER g4splat
VOLUME ["/data"]
EXPOSE 8000
CMD ["g4splat", "serve"]
