"""Shore app (FastAPI). Not built yet: see its issue."""
