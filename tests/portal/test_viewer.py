"""The mode-shape viewer of a job's page in headless Chromium (WebGL on SwiftShader) against a real
``freefree serve`` (Redis broker, API keys) and a real ``freefree worker``: the box tank with flexible walls,
free and controlled, its pendulum mode beside the controlled rigid rotation in two views; what was drawn
read back from the WebGL canvases; the mode facts beside them as in the result JSON; play, pause and scale
from the keyboard; one download per case; nothing from another host; no console error. Also benchmark 2's
beam, and the note a job without shapes shows."""
from __future__ import annotations

import json
import time
from pathlib import Path

import httpx
import numpy as np
import pytest

from cli.examples import write_box_tank_job
from cli.validate import write_beam_example
from freefree.shapes import decode
from tests.portal.conftest import KEYS, screenshot
from tests.portal.test_browser import all_css, by_css, off_host, wait, wait_css

pytestmark = [pytest.mark.browser, pytest.mark.service, pytest.mark.timeout(420)]

BACKGROUND = (0xf7, 0xf9, 0xfb)           # view.js

# what a WebGL canvas shows: the pixels unlike the background (its corner), how many colours (4 bits a
# channel), and whether any is warm (the red-yellow end of the displacement scale); a digest to tell frames
PIXELS = """
const gl = arguments[0];
const c = document.createElement('canvas');
c.width = gl.width; c.height = gl.height;
const ctx = c.getContext('2d');
ctx.drawImage(gl, 0, 0);
const d = ctx.getImageData(0, 0, c.width, c.height).data;
const bg = [d[0], d[1], d[2]];
let drawn = 0, warm = 0, digest = 0;
const colours = new Set();
for (let i = 0; i < d.length; i += 4) {
  digest = (digest * 31 + d[i] + 7 * d[i + 1] + 13 * d[i + 2]) % 1000000007;
  if (Math.abs(d[i] - bg[0]) + Math.abs(d[i + 1] - bg[1]) + Math.abs(d[i + 2] - bg[2]) < 24) continue;
  drawn += 1;
  colours.add(((d[i] >> 4) << 8) | ((d[i + 1] >> 4) << 4) | (d[i + 2] >> 4));
  if (d[i] > 170 && d[i + 2] < 110) warm += 1;
}
return { width: c.width, height: c.height, bg, drawn, colours: colours.size, warm, digest };
"""


def js_hz(x: float) -> str:
    """format.js hz(): two decimals, exponent form (1.23e-4) below 0.005 Hz."""
    if x != 0 and abs(x) < 0.005:
        mantissa, exponent = f"{x:.2e}".split("e")
        return f"{mantissa}e{int(exponent)}"
    return f"{x:.2f}"


def upload_and_submit(api: httpx.Client, spec_path: Path) -> str:
    """Upload every file the spec's model references, submit it, wait until it succeeded; the job id."""
    spec = json.loads(spec_path.read_text())
    model = spec["model"]

    def swap(ref):
        path = spec_path.parent / ref["path"]
        r = api.post("/v1/matrices", files={"file": (path.name, path.read_bytes())})
        assert r.status_code == 201, r.text
        return {"id": r.json()["matrices"][0]["id"]}
    for key, ref in list(model.items()):
        if isinstance(ref, dict) and "path" in ref:
            model[key] = swap(ref)
    model["geometric_stiffness"] = {k: swap(v) for k, v in model.get("geometric_stiffness", {}).items()}
    r = api.post("/v1/jobs", json=spec)
    assert r.status_code == 202, r.text
    job = r.json()["id"]
    t0 = time.monotonic()
    while time.monotonic() - t0 < 240:
        status = api.get(f"/v1/jobs/{job}", params={"wait": 10}).json()
        if status["status"] in ("succeeded", "failed", "cancelled"):
            break
    assert status["status"] == "succeeded", status
    return job


def counterpart(api: httpx.Client, result: dict, free: str, controlled: str) -> tuple[int, int]:
    """The free case's first unstable (pendulum) mode, and the controlled case's rigid mode most like it
    (the controlled rigid rotation): indices into each case's shapes."""
    shapes = {}
    for c in result["cases"]:
        if c["name"] in (free, controlled):
            r = api.get(c["shapes"]["download"])
            assert r.status_code == 200 and r.content[:8] == b"FFSHAPE1"
            shapes[c["name"]] = decode(r.content)
    head, values = shapes[free]
    k = next(i for i, m in enumerate(head["modes"]) if m["unstable"])
    pendulum = np.nan_to_num(values[k]).ravel()
    head, values = shapes[controlled]

    def likeness(i):
        v = np.nan_to_num(values[i]).ravel()
        return abs(v @ pendulum) / (np.linalg.norm(v) * np.linalg.norm(pendulum))
    rigid = [i for i, m in enumerate(head["modes"]) if m["type"] == "rigid"]
    return k, max(rigid, key=likeness)


def open_job(d, url, job):
    d.execute_cdp_cmd("Emulation.setEmulatedMedia", {"features": [{"name": "prefers-reduced-motion", "value": "reduce"}]})
    d.get(f"{url}/jobs/{job}")
    if wait(d, lambda d: all_css(d, "#api-key") or all_css(d, "table.eigen"), what="sign-in or the job"):
        if all_css(d, "#api-key"):
            by_css(d, "#api-key").send_keys(KEYS["alice"] + "\n")
    wait(d, lambda d: all_css(d, "table.eigen") or all_css(d, "#result .note.error"), 60, "the result shown")
    assert not all_css(d, "#result .note.error"), by_css(d, "#result").text


def view(d, i):
    return by_css(d, f'#mode-shapes .mode-view[data-view="{i}"]')


def show(d, i, case, mode):
    """Pick a case and a mode in view i; wait until it is drawn."""
    from selenium.webdriver.support.ui import Select
    v = view(d, i)
    Select(v.find_element("css selector", 'select[data-role="case"]')).select_by_value(case)
    wait(d, lambda d: v.get_attribute("data-state") == "ready" and v.get_attribute("data-case") == case, 60,
         f"view {i} shows {case}")
    Select(v.find_element("css selector", 'select[data-role="mode"]')).select_by_value(str(mode))
    wait(d, lambda d: v.get_attribute("data-mode") == str(mode), what=f"view {i} shows mode {mode}")
    return v


def facts(d, i) -> dict:
    """The mode's facts beside view i, as {label: text}."""
    rows = view(d, i).find_elements("css selector", ".mode-info table.kv tr")
    return {r.find_element("css selector", "th").text: r.find_element("css selector", "td").text for r in rows}


def pixels(d, i):
    return d.execute_script(PIXELS, view(d, i).find_element("css selector", "canvas"))


def console_problems(d) -> list[str]:
    """Every warning or error in the console (a failed request too), but the GPU's note that the tests'
    read-back of the canvas (PIXELS) stalled it."""
    return [e["message"] for e in d.get_log("browser") if e["level"] in ("WARNING", "SEVERE")
            and "GPU stall due to ReadPixels" not in e["message"]]


def shape_requests(d) -> list[str]:
    return [n for n in d.execute_script("return performance.getEntriesByType('resource').map((e) => e.name)")
            if "/shapes?case=" in n]


@pytest.fixture(scope="module")
def api(portal_server):
    with httpx.Client(base_url=portal_server["url"], headers={"Authorization": f"Bearer {KEYS['alice']}"},
                      timeout=60) as c:
        yield c


def test_box_tank_pendulum_mode_beside_the_controlled_rigid_rotation(browser, portal_server, api, tmp_path):
    from selenium.webdriver.common.keys import Keys
    d, url = browser, portal_server["url"]
    job = upload_and_submit(api, write_box_tank_job(tmp_path, n=6))
    result = api.get(f"/v1/jobs/{job}/result").json()
    assert [c["name"] for c in result["cases"]] == ["free", "controlled"]
    assert all(c["shapes"]["edges"] > 0 and c["shapes"]["modes"] == 8 for c in result["cases"])
    pendulum, rotation = counterpart(api, result, "free", "controlled")
    modes = {c["name"]: c["modes"] for c in result["cases"]}
    assert modes["free"][pendulum]["type"] == "unstable" and modes["controlled"][rotation]["type"] == "rigid"

    open_job(d, url, job)
    section = wait_css(d, "#mode-shapes .mode-view[data-state='ready']", timeout=60)
    # two views at first (two cases): free and controlled, mode 1 each, paused at full deflection (reduced motion)
    wait(d, lambda d: view(d, 1).get_attribute("data-state") == "ready", 60, "second view ready")
    assert [view(d, i).get_attribute("data-case") for i in (0, 1)] == ["free", "controlled"]
    assert by_css(d, "#shapes-play").get_attribute("aria-pressed") == "false"

    section = by_css(d, "#mode-shapes")
    d.execute_script("arguments[0].scrollIntoView({block: 'start'})", section)
    show(d, 0, "free", pendulum)
    show(d, 1, "controlled", rotation)
    for i, case, k in ((0, "free", pendulum), (1, "controlled", rotation)):
        m = modes[case][k]
        info = view(d, i).find_element("css selector", ".mode-info").text
        assert f"{case}, mode {m['mode']}" in info and "266 grids, 528 lines, 48 free-surface points" in info, info
        assert facts(d, i) == {"frequency": f"{js_hz(m['frequency_hz'])} Hz",
                               "eigenvalue": facts(d, i)["eigenvalue"], "type": m["type"],
                               "unstable": "yes" if m["unstable"] else "no",
                               "fluid kinetic-energy fraction": facts(d, i)["fluid kinetic-energy fraction"]}
        assert float(facts(d, i)["fluid kinetic-energy fraction"]) == pytest.approx(m["fluid_energy_fraction"], abs=5e-3)
        assert float(facts(d, i)["eigenvalue"].split()[0]) == pytest.approx(m["eigenvalue"], rel=1e-6, abs=1e-9)
        p = pixels(d, i)
        assert tuple(p["bg"]) == BACKGROUND, p
        assert p["width"] > 300 and p["drawn"] > 0.01 * p["width"] * p["height"], p      # the walls, the surface
        assert p["colours"] > 20 and p["warm"] > 0, p                   # coloured by displacement magnitude
    assert js_hz(modes["free"][pendulum]["frequency_hz"]) == "3.64"
    screenshot(d, "viewer_box_tank")

    # the keyboard: play (the frames change), pause, a larger scale
    play = by_css(d, "#shapes-play")
    before = pixels(d, 0)["digest"]
    play.send_keys(Keys.SPACE)
    wait(d, lambda d: play.get_attribute("aria-pressed") == "true" and play.text == "Pause", what="playing")
    wait(d, lambda d: pixels(d, 0)["digest"] != before, what="the mode moves")
    play.send_keys(Keys.SPACE)
    wait(d, lambda d: play.get_attribute("aria-pressed") == "false" and play.text == "Play", what="paused")
    still = pixels(d, 0)["digest"]
    time.sleep(0.3)
    assert pixels(d, 0)["digest"] == still                               # paused: nothing redrawn
    by_css(d, "#shapes-scale").send_keys(Keys.ARROW_RIGHT, Keys.ARROW_RIGHT)
    assert by_css(d, "#shapes-scale-value").text == "×1.2"
    # orbit with the keyboard: both views follow (same camera)
    other = pixels(d, 1)["digest"]
    canvas = view(d, 0).find_element("css selector", "canvas")
    canvas.send_keys(Keys.SHIFT + Keys.ARROW_LEFT)
    wait(d, lambda d: pixels(d, 1)["digest"] != other, what="the second view follows the first's camera")

    # one view only, then the other case there and back: still one download per case
    by_css(d, "#shapes-two").click()
    assert not view(d, 1).is_displayed()
    show(d, 0, "controlled", rotation)
    show(d, 0, "free", pendulum)
    assert sorted(shape_requests(d)) == sorted(url + c["shapes"]["download"] for c in result["cases"])

    # a narrow window: the views stack, nothing wider than the window
    by_css(d, "#shapes-two").click()
    d.set_window_size(420, 900)
    try:
        wait(d, lambda d: view(d, 1).is_displayed() and view(d, 1).rect["y"] > view(d, 0).rect["y"], what="stacked")
        assert d.execute_script("return document.documentElement.scrollWidth <= window.innerWidth + 1")
        assert pixels(d, 1)["drawn"] > 0
    finally:
        d.set_window_size(1366, 900)
    assert off_host(d, url) == []
    assert console_problems(d) == []


def test_benchmark_2_controlled_rigid_rotation(browser, portal_server, api, tmp_path):
    """The beam of benchmark 2 (c-set at s = 0: local sensing), its drawing as lines: the dead-load pendulum
    mode beside the controlled rigid rotation."""
    d, url = browser, portal_server["url"]
    spec_path = write_beam_example(tmp_path, cset="clamped", name="beam benchmark 2")
    spec = json.loads(spec_path.read_text())
    spec["model"]["drawing"] = {"path": "beam/drawing.csv"}
    spec["eigen"]["shapes"] = {"modes": 8}
    spec_path.write_text(json.dumps(spec))
    job = upload_and_submit(api, spec_path)
    result = api.get(f"/v1/jobs/{job}/result").json()
    pendulum, rotation = counterpart(api, result, "dead", "dead-controlled")
    open_job(d, url, job)
    wait(d, lambda d: all_css(d, "#mode-shapes .mode-view[data-view='1'][data-state='ready']"), 60, "views ready")
    show(d, 0, "dead", pendulum)
    show(d, 1, "dead-controlled", rotation)
    assert facts(d, 0)["frequency"] == "7.84 Hz" and facts(d, 0)["unstable"] == "yes"
    assert facts(d, 1)["type"] == "rigid"
    info = view(d, 0).find_element("css selector", ".mode-info").text
    assert "11 grids, 10 lines" in info and "rotations are not drawn" in info, info
    for i in (0, 1):
        p = pixels(d, i)
        assert p["drawn"] > 500 and p["colours"] > 10, p
    d.execute_script("arguments[0].scrollIntoView({block: 'start'})", by_css(d, "#mode-shapes"))
    time.sleep(0.3)
    screenshot(d, "viewer_beam_benchmark_2")
    assert off_host(d, url) == []
    assert console_problems(d) == []


def test_a_result_without_shapes_says_how_to_ask_for_them(browser, portal_server, api, tmp_path):
    d, url = browser, portal_server["url"]
    job = upload_and_submit(api, write_beam_example(tmp_path))
    open_job(d, url, job)
    note = wait_css(d, "#mode-shapes .note")
    assert '"eigen": {"shapes": {"modes": 10}}' in note.text
    names = d.execute_script("return performance.getEntriesByType('resource').map((e) => e.name)")
    assert not [n for n in names if "three" in n or "/viewer/" in n]        # the viewer's code is not even loaded
    assert console_problems(d) == []
