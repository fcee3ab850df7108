# freefree: one image for the API and the workers (the same commands the tests run).
FROM python:3.11-slim
ENV PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
WORKDIR /app
COPY pyproject.toml README.md ./
COPY freefree ./freefree
COPY schemas ./schemas
COPY jobs ./jobs
COPY worker ./worker
COPY service ./service
COPY cli ./cli
# PARDISO (MKL, about 700 MB) comes with the default dependencies on x86-64
RUN pip install .
RUN useradd --create-home freefree && mkdir -p /data && chown freefree /data
USER freefree
EXPOSE 8000
CMD ["freefree", "serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
