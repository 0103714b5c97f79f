"""The service's routes, one ``APIRouter`` per concern: ``health``, ``grasps`` (the mesh routes),
``forcegrasp.service.hand_routes`` (``GET /v1/hand``), ``jobs`` and ``forcegrasp.service.viewer.routes``
(``GET /viewer``, the browser viewer). Each validates and delegates."""

from __future__ import annotations

from forcegrasp.service import hand_routes
from forcegrasp.service.routes import grasps, health, jobs
from forcegrasp.service.viewer import routes as viewer

ROUTERS = (health.router, grasps.router, hand_routes.router, jobs.router, viewer.router)

__all__ = ["ROUTERS"]
