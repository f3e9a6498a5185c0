# The render worker of docker-compose.yml's "scale" profile on the host's NVIDIA GPU
# (needs the NVIDIA container toolkit); without this file it renders on lavapipe:
#   POSTGRES_PASSWORD=… DIAPHANE_SITE=… docker compose -f docker-compose.yml -f docker-compose.gpu.yml --profile scale up -d proxy-scale
services:
  render-worker:
    environment:
      DIAPHANE_ADAPTER: gpu
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: 1
              capabilities: [gpu]
