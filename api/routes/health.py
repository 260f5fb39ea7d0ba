"""``GET /api/health``: for probes (no token, any Host: api.middleware)."""

from fastapi import APIRouter

from aiea_service.archive.manifest import code_version

from ..deps import ArchiveRoot, OptionalManager
from ..models import Health

router = APIRouter(tags=["meta"])


@router.get("/health", operation_id="health", response_model=Health)
async def health(root: ArchiveRoot, m: OptionalManager) -> dict:
    """Healthy while starting too (no manager yet: no runs, ray n/a).

    Async, and reads only memory: it answers from the event loop even while a read flood holds every
    worker thread (issue 30)."""
    return {"status": "ok", "version": code_version(), "active_runs": len(m.active()) if m else 0,
            "archive": root.name, "ray": m.ray_status() if m is not None and hasattr(m, "ray_status") else "n/a"}
