"""The portal in headless Chromium against a real ``freefree serve`` (Redis broker, API keys) and a real
``freefree worker``: sign in, upload (dropped and picked files), a template filled with the uploads, a 422
beside its field, the job followed live to its end, the eigen table, a case toggled on the FRF plot, the CSV
and JSON downloads, a bookmarked job page, a narrow window; cancel from the job list; the API docs offline."""
from __future__ import annotations

import csv
import io
import json
import time
from pathlib import Path

import httpx
import pytest

from tests.portal.conftest import KEYS, screenshot

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.timeout(420)]

REPO = Path(__file__).resolve().parents[2]
BEAM = REPO / "examples" / "beam"
FILES = ("dofs.csv", "M.mtx", "K.mtx", "KG.mtx")

DROP = """
const [selector, files] = arguments;
const transfer = new DataTransfer();
for (const [name, text] of files) transfer.items.add(new File([text], name));
const zone = document.querySelector(selector);
for (const type of ['dragover', 'drop']) {
  zone.dispatchEvent(new DragEvent(type, { dataTransfer: transfer, bubbles: true, cancelable: true }));
}
"""


def by_css(driver, selector):
    from selenium.webdriver.common.by import By
    return driver.find_element(By.CSS_SELECTOR, selector)


def all_css(driver, selector):
    from selenium.webdriver.common.by import By
    return driver.find_elements(By.CSS_SELECTOR, selector)


def wait(driver, condition, timeout=30, what=""):
    from selenium.webdriver.support.ui import WebDriverWait
    return WebDriverWait(driver, timeout, poll_frequency=0.1).until(lambda d: condition(d), what)


def wait_css(driver, selector, timeout=30):
    return wait(driver, lambda d: all_css(d, selector) and all_css(d, selector)[0], timeout, selector)


def click_css(driver, selector, timeout=30):
    """Click the first element that matches, finding it again when the live job list re-rendered it
    between finding and clicking (a stale element)."""
    from selenium.common.exceptions import StaleElementReferenceException

    def clicked(d):
        try:
            found = all_css(d, selector)
            if found:
                found[0].click()
            return bool(found)
        except StaleElementReferenceException:
            return False
    wait(driver, clicked, timeout, selector)


def downloaded(folder: Path, suffix: str, timeout=30) -> Path:
    """The newest finished download with that suffix."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        done = sorted((p for p in folder.iterdir() if p.suffix == suffix), key=lambda p: p.stat().st_mtime)
        if done and not list(folder.glob("*.crdownload")):
            return done[-1]
        time.sleep(0.1)
    raise AssertionError(f"no {suffix} download in {folder}: {list(folder.iterdir())}")


def off_host(driver, url: str) -> list[str]:
    """Every resource the page loaded from anywhere but the service."""
    names = driver.execute_script("return performance.getEntriesByType('resource').map((e) => e.name)")
    return [n for n in names if not n.startswith(url + "/")]


def uncaught(driver) -> list[str]:
    return [e["message"] for e in driver.get_log("browser")
            if e["level"] == "SEVERE" and e.get("source") != "network"]


def sign_in(d, url):
    d.get(url)
    key = wait_css(d, "#api-key")
    key.send_keys("not-a-key\n")
    wait(d, lambda d: "does not know this key" in by_css(d, "form.signin").text, what="unknown key refused")
    screenshot(d, "portal_sign_in")
    key = by_css(d, "#api-key")
    key.clear()
    key.send_keys(KEYS["alice"] + "\n")
    wait(d, lambda d: "signed in as alice" in by_css(d, "#who").text, what="signed in")


def test_sign_in_upload_submit_follow_and_read_the_result(browser, portal_server):
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import Select
    d, url = browser, portal_server["url"]
    api = httpx.Client(base_url=url, headers={"Authorization": f"Bearer {KEYS['alice']}"}, timeout=30)
    sign_in(d, url)

    # upload: the DOF table dropped onto the zone, the matrices picked with the file chooser
    wait_css(d, "#dropzone")
    d.execute_script(DROP, "#dropzone", [["dofs.csv", (BEAM / "dofs.csv").read_text()]])
    wait(d, lambda d: len(all_css(d, "#upload-log li.ok")) == 1, what="dropped DOF table uploaded")
    by_css(d, "#upload-input").send_keys("\n".join(str(BEAM / n) for n in FILES[1:]))
    wait(d, lambda d: len(all_css(d, "#upload-log li.ok")) == 4, 60, "picked matrices uploaded")
    log = by_css(d, "#upload-log").text
    assert "dofs: CSV DOF table · 22 × 5 · 22 DOF" in log, log
    assert "M: Matrix Market · 22 × 22 · symmetric · sparse, 124 non-zeros" in log, log
    wait(d, lambda d: len(all_css(d, "#matrix-table tbody tr")) == 4, what="matrix list")
    ids = {m["name"]: m["id"] for m in api.get("/v1/matrices").json()["matrices"]}

    # an example template, its references filled with those uploads
    Select(by_css(d, "#template")).select_by_value("beam_frf")
    wait_css(d, '[data-named="model.mass"] select')
    for named, name in (("model.dof_table", "dofs"), ("model.mass", "M"), ("model.stiffness", "K"),
                        ("model.geometric_stiffness.dead", "KG")):
        wait(d, lambda d: by_css(d, f'[data-named="{named}"] select').get_attribute("value") == ids[name],
             what=f"{named} filled with {name}")

    # the service's 422 beside the field it names; then corrected and sent
    d.execute_script("window.__samePage = true")
    cset = by_css(d, '[data-named="erd.cset"] input')
    cset.clear()
    cset.send_keys("[[1, 2], [77, 2]]")
    by_css(d, "#submit-job").click()
    field = wait(d, lambda d: by_css(d, '[data-named="erd.cset"] .field-error').text, what="422 at the field")
    assert field == "erd.cset: grid 77 is not in the DOF table"
    assert "has-error" in by_css(d, '[data-named="erd.cset"]').get_attribute("class")
    assert d.switch_to.active_element == by_css(d, '[data-named="erd.cset"] input')
    screenshot(d, "portal_422")
    cset.clear()
    cset.send_keys("[[1, 2], [11, 2]]")
    by_css(d, "#submit-job").click()
    link = wait_css(d, "#submit-status a")
    job_id = link.get_attribute("href").rsplit("/", 1)[1]
    assert job_id.startswith("job_")

    # the job list follows the job to its end from the event stream (no reload)
    row = f'#job-table tr[data-id="{job_id}"]'
    wait(d, lambda d: all_css(d, f'{row}[data-status="succeeded"]'), 120, "job succeeded in the list")
    assert "done 100 %" in by_css(d, row).text
    assert d.execute_script("return window.__samePage === true")
    screenshot(d, "portal_home", full=True)

    # the job's page: eigen table per case (tabs, keyboard), control block, FRF plot
    by_css(d, f"{row} a").click()
    wait(d, lambda d: d.current_url == f"{url}/jobs/{job_id}", what="job page address")
    wait_css(d, "table.eigen")
    assert d.execute_script("return window.__samePage === true")        # a page change without a reload
    result = api.get(f"/v1/jobs/{job_id}/result").json()

    def eigen_rows():
        panel = [p for p in all_css(d, '[role="tabpanel"]') if p.is_displayed()][0]
        return [[td.text for td in tr.find_elements("css selector", "td")]
                for tr in panel.find_elements("css selector", "table.eigen tbody tr")]
    rows = eigen_rows()
    assert len(rows) == 12
    assert [r[1] for r in rows[2:5]] == ["35.61", "98.18", "192.60"]
    assert [r[3] for r in rows[:3]] == ["rigid", "rigid", "elastic"]
    tab_list = all_css(d, '[role="tab"]')
    assert [t.text for t in tab_list] == ["unloaded", "dead", "dead-controlled"]
    tab_list[0].click()
    d.switch_to.active_element.send_keys(Keys.ARROW_RIGHT)
    wait(d, lambda d: tab_list[1].get_attribute("aria-selected") == "true", what="arrow key moves the tab")
    rows = eigen_rows()
    assert rows[0][1] == "7.84" and rows[0][3] == "unstable" and rows[0][4] == "yes", rows[0]
    d.switch_to.active_element.send_keys(Keys.END)
    wait(d, lambda d: tab_list[2].get_attribute("aria-selected") == "true", what="End moves to the last tab")
    panel = [p for p in all_css(d, '[role="tabpanel"]') if p.is_displayed()][0]
    assert "K_rr before control" in panel.text and "control moment stiffness" in panel.text
    control = result["cases"][2]["control"]
    assert f"{control['moment_stiffness'][1][1]:.0f}" in panel.text              # 2000 N m
    assert "Sturm check" in panel.text
    assert "rigid-body mass X'MX" in by_css(d, "#result").text

    plot = wait_css(d, '.plot[data-output="tip_acc"] canvas')
    assert plot.size["width"] > 300
    box = by_css(d, '.plot[data-output="tip_acc"]')
    assert box.get_attribute("data-visible") == "unloaded|dead|dead-controlled"
    section = by_css(d, 'section.frf[data-output="tip_acc"]')
    toggle = section.find_element("css selector", 'input[data-case="dead"]')
    toggle.click()
    wait(d, lambda d: box.get_attribute("data-visible") == "unloaded|dead-controlled", what="case hidden")
    assert not toggle.is_selected()
    section.find_element("css selector", 'input[id$="-logx"]').click()
    wait_css(d, '.plot[data-output="tip_acc"] canvas')
    assert box.get_attribute("data-visible") == "unloaded|dead-controlled"      # kept across a redraw
    assert "Peaks, and the resonances" in section.text and "-10.5 %" in section.text
    d.execute_script("arguments[0].scrollIntoView()", section)
    screenshot(d, "portal_frf")

    # downloads: one curve as CSV, the result JSON
    section.find_element("css selector", 'button[data-csv="dead-controlled"]').click()
    rows = list(csv.reader(io.StringIO(downloaded(d.downloads, ".csv").read_text())))
    curve = result["cases"][2]["frf"]
    assert len(rows) == len(curve["frequency_hz"]) + 1
    mag = [i for i, h in enumerate(rows[0]) if "magnitude" in h][0]
    assert float(rows[1][mag]) == pytest.approx(curve["outputs"][0]["magnitude"][0], rel=1e-9)
    by_css(d, "#download-json").click()
    assert json.loads(downloaded(d.downloads, ".json").read_text()) == result
    screenshot(d, "portal_job", full=True, max_height=2400)

    # bookmarkable: the job's address opened afresh (the key stays in the tab's session storage)
    d.get(f"{url}/jobs/{job_id}")
    wait_css(d, "table.eigen")
    assert by_css(d, "h1").text == "beam FRF: dead load vs unloaded"
    assert off_host(d, url) == []

    # a narrow window: nothing wider than the window (wide tables scroll inside their own box)
    d.set_window_size(420, 900)
    try:
        time.sleep(0.5)
        assert d.execute_script("return document.documentElement.scrollWidth <= window.innerWidth + 1")
        screenshot(d, "portal_job_narrow")
        d.get(url)
        wait_css(d, "#job-table tbody tr")
        assert d.execute_script("return document.documentElement.scrollWidth <= window.innerWidth + 1")
    finally:
        d.set_window_size(1366, 900)
    assert uncaught(d) == []


def test_cancel_from_the_job_list(browser, portal_server, make_client):
    """A job queued where no worker listens (an in-process API on the same store), cancelled in the list."""
    from tests.service.test_api import upload_spec
    d, url = browser, portal_server["url"]
    headers = {"Authorization": f"Bearer {KEYS['alice']}"}
    c = make_client(queue="idle", api_keys=",".join(f"{w}:{k}" for w, k in KEYS.items()))
    spec = upload_spec(c, REPO / "examples" / "beam_benchmark_1.json", headers=headers)
    spec["name"] = "waits in the queue"
    job = c.post("/v1/jobs", json=spec, headers=headers).json()
    d.get(url)
    if all_css(d, "#api-key"):
        by_css(d, "#api-key").send_keys(KEYS["alice"] + "\n")
    row = f'#job-table tr[data-id="{job["id"]}"]'
    click_css(d, f'{row}[data-status="queued"] button')
    wait(d, lambda d: all_css(d, f'{row}[data-status="cancelled"]'), what="cancelled in the list")
    assert c.get(f"/v1/jobs/{job['id']}", headers=headers).json()["status"] == "cancelled"


@pytest.mark.parametrize("path,ready", [
    ("/docs", "return document.querySelector('.swagger-ui .info .title')?.textContent || ''"),
    ("/redoc", "return document.querySelector('h1')?.textContent || ''"),
])
def test_api_docs_render_from_local_files(browser, portal_server, path, ready):
    d, url = browser, portal_server["url"]
    d.get(url + path)
    wait(d, lambda d: "freefree" in d.execute_script(ready), 60, f"{path} rendered")
    wait(d, lambda d: "/v1/jobs" in d.find_element("tag name", "body").text, 60, f"{path} lists the operations")
    assert off_host(d, url) == []
    blocked = [e["message"] for e in d.get_log("browser") if "Content Security Policy" in e["message"]]
    assert blocked == [], blocked                 # nothing was even tried elsewhere, nor refused by the policy
    screenshot(d, f"api{path.replace('/', '_')}")


def test_a_folder_fills_the_launcher_template_by_its_paths(browser, portal_server, tmp_path):
    """The launcher's two substructures have files of the same names (vehicle/mass.npz, payload/mass.npz):
    a folder picked as a whole keeps their paths, and each reference gets the file from its own folder."""
    import subprocess
    import sys

    from selenium.webdriver.support.ui import Select
    d, url = browser, portal_server["url"]
    folder = tmp_path / "launcher"
    subprocess.run([sys.executable, "-m", "cli.main", "example", "launcher", str(folder)], check=True, cwd=REPO,
                   capture_output=True, timeout=300)
    spec = json.loads((folder / "launcher.json").read_text())
    d.get(url)
    if all_css(d, "#api-key"):
        by_css(d, "#api-key").send_keys(KEYS["alice"] + "\n")
    folder_input = wait_css(d, "#upload-folder")          # rendered by the matrices view once signed in
    before = len(all_css(d, "#upload-log li.ok"))
    folder_input.send_keys(str(folder))
    n_files = sum(1 for p in folder.rglob("*") if p.suffix in (".csv", ".npz"))
    wait(d, lambda d: len(all_css(d, "#upload-log li.ok")) - before == n_files, 120, "folder uploaded")
    assert "skipped (not a matrix file)" in by_css(d, "#upload-log").text          # the spec files
    paths = d.execute_script("return JSON.parse(sessionStorage.getItem('freefree.uploadPaths'))")
    Select(by_css(d, "#template")).select_by_value("launcher")
    wait_css(d, '[data-named="substructures[payload].mass"] select')
    for sub in spec["substructures"]:
        for key in ("dof_table", "mass", "stiffness"):
            named = f"substructures[{sub['name']}].{key}"
            chosen = wait(d, lambda d: by_css(d, f'[data-named="{named}"] select').get_attribute("value"), what=named)
            assert paths[chosen] == f"launcher/{sub[key]['path']}", (named, paths[chosen])
    screenshot(d, "portal_launcher_template")
