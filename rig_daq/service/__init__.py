"""The REST service (FastAPI on uvicorn) around the alpine-braking test."""
