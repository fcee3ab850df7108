"""The portal's pages and assets as the API serves them (no browser): every asset is local and served,
every ES module import resolves, the API docs reference no other host, the auth endpoint, the templates."""
from __future__ import annotations

import json
import re
import subprocess
import sys
from html.parser import HTMLParser
from pathlib import Path
from urllib.parse import urljoin, urlsplit

import pytest
from fastapi.testclient import TestClient

from jobs.settings import Settings
from schemas.spec import parse_spec_json
from service.main import create_app
from service.portal import STATIC

REPO = Path(__file__).resolve().parents[2]
TEMPLATES = STATIC / "templates"


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    app = create_app(Settings(_env_file=None, broker_url=None, data_dir=tmp_path_factory.mktemp("data"),
                              api_keys="alice:static-key-a"))
    with TestClient(app) as c:
        yield c


class Links(HTMLParser):
    """Every URL an HTML page loads or links (src, href), and its inline scripts."""

    def __init__(self):
        super().__init__()
        self.urls, self.scripts, self._in_script = [], [], False

    def handle_starttag(self, tag, attrs):
        for k, v in attrs:
            if k in ("src", "href", "spec-url", "action") and v:
                self.urls.append(v)
        self._in_script = tag == "script" and not dict(attrs).get("src")

    def handle_endtag(self, tag):
        self._in_script = False

    def handle_data(self, data):
        if self._in_script and data.strip():
            self.scripts.append(data)


def links(html: str) -> Links:
    p = Links()
    p.feed(html)
    return p


def external(url: str) -> bool:
    parts = urlsplit(url)
    return bool(parts.netloc) or url.startswith("//") or parts.scheme not in ("", "data", "blob")


@pytest.mark.parametrize("path", ["/", "/jobs/job_0123456789abcdef0123456789abcdef"])
def test_portal_pages_are_one_local_page_with_a_strict_policy(client, path):
    r = client.get(path)
    assert r.status_code == 200 and r.headers["content-type"].startswith("text/html")
    assert "default-src 'self'" in r.headers["content-security-policy"]
    found = links(r.text)
    assert found.urls and not [u for u in found.urls if external(u)], found.urls
    for url in found.urls:
        if url.startswith("/") and not url.startswith("/#") and url not in ("/", "/docs", "/redoc"):
            assert client.get(url).status_code == 200, url


def _imports(text: str) -> list[str]:
    """The modules a script imports: static imports at the start of a line, and dynamic import('...')."""
    static = re.findall(r"""^\s*import\s+(?:[^'"]*?\s+from\s+)?['"]([^'"]+)['"]""", text, flags=re.M)
    return static + re.findall(r"""\bimport\(\s*['"]([^'"]+)['"]\s*\)""", text)


def test_every_module_import_resolves_and_is_served(client):
    seen, todo = set(), ["/assets/js/main.js"]
    while todo:
        url = todo.pop()
        if url in seen:
            continue
        seen.add(url)
        r = client.get(url)
        assert r.status_code == 200, url
        assert "javascript" in r.headers["content-type"], (url, r.headers["content-type"])
        for spec in _imports(r.text):
            assert spec.startswith("."), f"{url} imports {spec!r}: only relative imports of local files"
            todo.append(urljoin(url, spec))
    names = {Path(u).name for u in seen}
    assert {"main.js", "frf.js", "uPlot.esm.js", "specform.js", "events.js", "viewer.js", "three.module.js",
            "three.core.js", "OrbitControls.js"} <= names
    paths = {u.removeprefix("/assets/") for u in seen}
    ours = {str(p.relative_to(STATIC)) for p in (STATIC / "js").rglob("*.js")}
    assert ours <= paths, f"modules no page imports: {sorted(ours - paths)}"


@pytest.mark.parametrize("path,asset", [("/docs", "swagger-ui-bundle.js"), ("/redoc", "redoc.standalone.js")])
def test_api_docs_are_served_from_local_files(client, path, asset):
    r = client.get(path)
    assert r.status_code == 200
    found = links(r.text)
    assert not [u for u in found.urls if external(u)], found.urls
    assert not re.search(r"https?://|//[a-z0-9-]+\.[a-z]", " ".join(found.scripts)), found.scripts
    assert any(u.endswith(asset) for u in found.urls)
    for url in found.urls:
        a = client.get(url)
        assert a.status_code == 200 and len(a.content) > 0, url
    assert client.get("/openapi.json").status_code == 200


def test_vendored_files_come_with_their_licences():
    vendor = STATIC / "vendor"
    for lib in ("uplot", "swagger-ui", "redoc", "three"):
        assert (vendor / lib / "LICENSE").is_file(), lib
    versions = (vendor / "VERSIONS").read_text()
    assert "uplot" in versions and "swagger-ui-dist" in versions and "redoc" in versions and "three" in versions


def test_auth_endpoint_says_whether_a_key_is_needed(client, tmp_path):
    assert client.get("/v1/auth").json() == {"auth_required": True, "authenticated": False, "principal": None,
                                             "scheme": "Bearer"}
    ok = client.get("/v1/auth", headers={"Authorization": "Bearer static-key-a"}).json()
    assert ok["authenticated"] and ok["principal"] == "alice"
    assert not client.get("/v1/auth", headers={"Authorization": "Bearer wrong"}).json()["authenticated"]
    assert "/v1/auth" in client.get("/openapi.json").json()["paths"]
    with TestClient(create_app(Settings(_env_file=None, broker_url=None, data_dir=tmp_path))) as open_:
        assert open_.get("/v1/auth").json() == {"auth_required": False, "authenticated": True,
                                                "principal": "local", "scheme": "Bearer"}


def test_unknown_asset_is_a_json_404(client):
    r = client.get("/assets/js/nothing.js")
    assert r.status_code == 404 and r.json()["code"] == "not_found"


# -- the example templates -----------------------------------------------------------------------------------

def _index() -> list[dict]:
    return json.loads((TEMPLATES / "index.json").read_text())["templates"]


def test_templates_are_valid_specs():
    ids = {t["id"] for t in _index()}
    assert {"beam_benchmark_1", "beam_frf", "box_tank", "box_tank_analysis", "launcher"} <= ids
    for t in _index():
        parse_spec_json((TEMPLATES / t["file"]).read_text())


@pytest.mark.parametrize("name", ["beam_benchmark_1.json", "beam_frf.json"])
def test_beam_templates_are_the_examples(name):
    assert json.loads((TEMPLATES / name).read_text()) == json.loads((REPO / "examples" / name).read_text())


def test_launcher_templates_are_what_freefree_example_writes(tmp_path):
    subprocess.run([sys.executable, "-m", "cli.main", "example", "launcher", str(tmp_path)], check=True, cwd=REPO,
                   capture_output=True, timeout=300)
    for name in ("launcher.json", "launcher_prestress.json"):
        assert json.loads((TEMPLATES / name).read_text()) == json.loads((tmp_path / name).read_text()), name


def test_box_tank_analysis_template_is_what_freefree_example_writes(tmp_path):
    subprocess.run([sys.executable, "-m", "cli.main", "example", "box_tank", str(tmp_path)], check=True, cwd=REPO,
                   capture_output=True, timeout=300)
    template = json.loads((TEMPLATES / "box_tank_analysis.json").read_text())
    assert template == json.loads((tmp_path / "box_tank.json").read_text())
    assert template["eigen"]["shapes"]["modes"] == 8 and "drawing" in template["model"]


def test_box_tank_template_is_the_papers_tank():
    from freefree.builders.box_tank import A, B, FILL, G, HEIGHT, RHO_WATER
    liquid = json.loads((TEMPLATES / "box_tank.json").read_text())["liquid"]
    assert liquid["dims"] == [A, B, HEIGHT] and liquid["fill_height"] == FILL
    assert liquid["density"] == RHO_WATER and liquid["gravity"] == G
