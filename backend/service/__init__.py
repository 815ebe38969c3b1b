"""The teaching service's HTTP API (FastAPI)."""
