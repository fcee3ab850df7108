"""The portal and the API documentation, served by the API process itself.

- ``/`` and ``/jobs/{id}``: the portal, one HTML page with plain ES modules (no build step); a job's page is
  bookmarkable because both paths answer the same page and the page routes on its own address.
- ``/assets/...``: its scripts, styles, example templates and the vendored libraries (uPlot, Swagger UI,
  ReDoc, each with its licence; ``assets/vendor/update.sh`` fetches them again from the npm registry). No
  page loads anything from another host: the portal's pages say so in their Content-Security-Policy.
- ``/docs`` and ``/redoc``: Swagger UI and ReDoc on those local files, so they work offline.
- ``GET /v1/auth``: whether the service wants an API key, and whether the one sent is known (the portal asks
  before it shows its sign-in form; no key needed to ask).
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from fastapi import APIRouter, FastAPI, Request
from fastapi.openapi.docs import get_redoc_html, get_swagger_ui_html
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel

from service.dependencies import principal
from service.errors import ApiError

STATIC = Path(__file__).resolve().parent / "static"
ASSETS = "/assets"

# the portal's own pages: same origin only (the vendored libraries are files of this service);
# style attributes are set by uPlot from script, which 'self' allows
PORTAL_CSP = ("default-src 'self'; script-src 'self'; style-src 'self'; img-src 'self' data: blob:; "
              "connect-src 'self'; object-src 'none'; base-uri 'none'; form-action 'self'; frame-ancestors 'none'")

# the API docs: Swagger UI starts from an inline script, ReDoc injects its styles and runs its search in a
# blob worker; still nothing from another host
DOCS_CSP = ("default-src 'self'; script-src 'self' 'unsafe-inline'; style-src 'self' 'unsafe-inline'; "
            "img-src 'self' data: blob:; font-src 'self' data:; worker-src 'self' blob:; connect-src 'self'; "
            "object-src 'none'; base-uri 'none'; frame-ancestors 'none'")

router = APIRouter()


class AuthInfo(BaseModel):
    auth_required: bool
    authenticated: bool
    principal: Optional[str] = None
    scheme: str = "Bearer"


@router.get("/v1/auth", response_model=AuthInfo, tags=["auth"],
            summary="Whether API keys are configured, and whether the key sent (if any) is known; needs no key")
def auth_info(request: Request) -> AuthInfo:
    required = bool(request.app.state.key_table)
    try:
        who = principal(request)
    except ApiError:
        return AuthInfo(auth_required=required, authenticated=False)
    return AuthInfo(auth_required=required, authenticated=True, principal=who)


def _page() -> FileResponse:
    return FileResponse(STATIC / "index.html", media_type="text/html",
                        headers={"Cache-Control": "no-cache", "Content-Security-Policy": PORTAL_CSP,
                                 "X-Content-Type-Options": "nosniff", "Referrer-Policy": "same-origin"})


@router.get("/", include_in_schema=False)
def portal_home():
    return _page()


@router.get("/jobs/{job_id}", include_in_schema=False)
def portal_job(job_id: str):
    # the page reads the id from its address and asks the API; an unknown id is shown there
    return _page()


def _docs_router(app: FastAPI) -> APIRouter:
    docs = APIRouter(include_in_schema=False)
    title = f"{app.title} API"
    vendor = f"{ASSETS}/vendor"

    def local(page):
        page.headers["Content-Security-Policy"] = DOCS_CSP
        return page

    @docs.get("/docs")
    def swagger_ui():
        return local(get_swagger_ui_html(openapi_url=app.openapi_url, title=title + " (Swagger UI)",
                                   swagger_js_url=f"{vendor}/swagger-ui/swagger-ui-bundle.js",
                                   swagger_css_url=f"{vendor}/swagger-ui/swagger-ui.css",
                                   swagger_favicon_url=f"{ASSETS}/favicon.svg",
                                   # the default validator badge would ask validator.swagger.io
                                   swagger_ui_parameters={"validatorUrl": None}))

    @docs.get("/redoc")
    def redoc():
        return local(get_redoc_html(openapi_url=app.openapi_url, title=title + " (ReDoc)",
                                    redoc_js_url=f"{vendor}/redoc/redoc.standalone.js",
                                    redoc_favicon_url=f"{ASSETS}/favicon.svg", with_google_fonts=False))
    return docs


def install(app: FastAPI) -> None:
    """The portal's routes, its assets and the local API docs (create the app with docs_url=None and
    redoc_url=None, so FastAPI's CDN-backed pages are not registered)."""
    app.include_router(router)
    app.include_router(_docs_router(app))
    app.mount(ASSETS, StaticFiles(directory=STATIC), name="assets")
