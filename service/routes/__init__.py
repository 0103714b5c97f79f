"""The service's routes, one ``APIRouter`` per concern: ``health``, ``grasps`` (the mesh routes),
``forcegrasp.service.hand_routes`` (``GET /v1/hand``) and ``jobs``. Each validates and delegates."""

from __future__ import annotations

from forcegrasp.service import hand_routes
from forcegrasp.service.routes import grasps, health, jobs

ROUTERS = (health.router, grasps.router, hand_routes.router, jobs.router)

__all__ = ["ROUTERS"]
