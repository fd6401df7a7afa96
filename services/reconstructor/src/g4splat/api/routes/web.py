"""The web app at `/`: its page and its built assets (sources and build in services/reconstructor/web/).

The bundle is built ahead and shipped inside the package, so the page needs no network at run
time. The page keeps its state in the URL's fragment (`/#/jobs/<id>`), so `/` is its only route.
"""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter, FastAPI
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

WEB_DIR = Path(__file__).resolve().parents[1] / "web"
"""The built web app: index.html and assets/ (written by `npm run build` in services/reconstructor/web)."""

router = APIRouter(include_in_schema=False)


@router.get("/")
def index() -> FileResponse:
    return FileResponse(WEB_DIR / "index.html", media_type="text/html; charset=utf-8",
                        headers={"Cache-Control": "no-cache"})


def install_web_app(app: FastAPI) -> None:
    """Serve the page at `/` and its assets under `/assets/`."""
    app.include_router(router)
    app.mount("/assets", StaticFiles(directory=WEB_DIR / "assets"), name="assets")
