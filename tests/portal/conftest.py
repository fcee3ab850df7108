"""Fixtures of the portal tests: a real ``freefree serve`` (Redis broker, API keys) with a real ``freefree
worker`` (the service tests' fixtures), and headless Debian Chromium driven by selenium."""
from __future__ import annotations

import importlib.util
import os
import shutil
import sys
from pathlib import Path

import pytest

from tests.service import conftest as service
from tests.service.conftest import base_env, free_port, start, stop, wait_ready

# the service tests' fixtures: Redis, the module's data dir, a real worker on it, in-process API clients
redis_env, data_dir, redis_worker, make_client = (service.redis_env, service.data_dir, service.redis_worker,
                                                  service.make_client)

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
KEYS = {"alice": "portal-key-alice", "bob": "portal-key-bob"}
SCREENSHOTS = os.environ.get("FREEFREE_PORTAL_SCREENSHOTS")     # also keep the screenshots here (docs/)


def browser_missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    if not CHROMIUM.exists() or not CHROMEDRIVER.exists():
        return (f"Debian's Chromium is not installed ({CHROMIUM}, {CHROMEDRIVER}): "
                "apt-get install -y chromium chromium-driver")
    if importlib.util.find_spec("selenium") is None:
        return "selenium is not installed (pip install -e '.[test]')"
    return None


@pytest.fixture(scope="module")
def portal_server(redis_env, data_dir, redis_worker, tmp_path_factory):
    """``freefree serve`` with API keys on the queue the module's worker consumes, sharing its data dir."""
    root = tmp_path_factory.mktemp("portal-serve")
    port = free_port()
    keys = ",".join(f"{who}:{key}" for who, key in KEYS.items())
    proc = start([sys.executable, "-m", "cli.main", "serve", "--port", str(port), "--data-dir", str(data_dir)],
                 base_env(FREEFREE_BROKER_URL=redis_env["broker_url"], FREEFREE_QUEUE=redis_env["queue"],
                          FREEFREE_API_KEYS=keys), root / "serve.log")
    url = f"http://127.0.0.1:{port}"
    try:
        wait_ready(url, proc, root / "serve.log", timeout=60)
        yield {"url": url, "log": root / "serve.log"}
    finally:
        stop(proc, grace=10)


@pytest.fixture(scope="module")
def browser(tmp_path_factory):
    why = browser_missing()
    if why:
        pytest.skip(why)
    os.environ.setdefault("SE_OFFLINE", "true")          # selenium must not look for a browser download
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    downloads = tmp_path_factory.mktemp("downloads")
    opts = Options()
    opts.binary_location = str(CHROMIUM)
    # WebGL (the mode-shape viewer) without a GPU: Chromium's software renderer, SwiftShader, which it now
    # uses only when asked (otherwise a deprecation warning, and later no WebGL at all)
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--disable-gpu",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader",
                "--window-size=1366,900", "--lang=en-GB", "--no-first-run", "--disable-extensions"):
        opts.add_argument(arg)
    opts.add_experimental_option("prefs", {"download.default_directory": str(downloads),
                                           "download.prompt_for_download": False})
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER)), options=opts)
    driver.execute_cdp_cmd("Browser.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)})
    driver.set_page_load_timeout(60)
    driver.downloads = downloads
    driver.shots = tmp_path_factory.mktemp("screenshots")
    try:
        yield driver
    finally:
        driver.quit()


def screenshot(driver, name: str, full: bool = False, max_height: int = 2600) -> Path:
    """A PNG of the window (``full``: of the whole page, up to ``max_height`` px), in the test's folder and,
    with FREEFREE_PORTAL_SCREENSHOTS set, there too."""
    path = driver.shots / f"{name}.png"
    size = driver.get_window_size()
    if full:
        driver.execute_script("window.scrollTo(0, 0)")
        height = driver.execute_script("return document.documentElement.scrollHeight")
        driver.set_window_size(size["width"], min(max_height, max(size["height"], height + 120)))
    try:
        driver.save_screenshot(str(path))
    finally:
        if full:
            driver.set_window_size(size["width"], size["height"])
    if SCREENSHOTS:
        Path(SCREENSHOTS).mkdir(parents=True, exist_ok=True)
        shutil.copy(path, Path(SCREENSHOTS) / path.name)
    return path
