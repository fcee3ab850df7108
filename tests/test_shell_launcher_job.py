"""The shell-tank launcher through jobs (``freefree example shell_launcher`` + ``freefree run``): the paper's
booster-oscillation load case in four prestress cases and the control comparison; what they print and the
peak table are the README's, computed here."""
import contextlib
import io
import json
import re
from pathlib import Path

import numpy as np
import pytest

from cli.main import main

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()
SECTION = README[README.index("#### Shell tanks and the booster-oscillation load case"):]
SECTION = SECTION[:SECTION.index("\n### ")]
A = 4.5 * 9.81

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def jobs(tmp_path_factory):
    """Both specs written by the example and run by the CLI (the job path); their printed summaries."""
    folder = tmp_path_factory.mktemp("shell_launcher")
    printed = {}
    assert main(["example", "shell_launcher", str(folder / "job")]) == 0
    results = {}
    for key in ("prestress", "control"):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            assert main(["run", str(folder / "job" / f"shell_launcher_{key}.json"), "-o", str(folder / f"{key}.json"),
                         "--plots", str(folder / f"plots_{key}")]) == 0
        printed[key] = buf.getvalue()
        results[key] = json.loads((folder / f"{key}.json").read_text())
    return folder, results, printed


def main_resonance(result: dict) -> list[dict]:
    """Per case: the resonance of the payload's Fx matched to the reference case's largest in-band one (the
    comparison block), with the frequency of the case's mode nearest to it (``mode_hz``) and its change
    against the reference case's (``mode_change_percent``; the peaks' frequencies are grid points)."""
    cases = result["comparison"]["outputs"][0]["cases"]
    ref = max(cases[0]["resonances"], key=lambda r: r["magnitude"])
    out = []
    for c, case in zip(cases, result["cases"]):
        r = next(r for r in c["resonances"] if r["reference_hz"] == ref["reference_hz"])
        f = np.array([m["frequency_hz"] for m in case["modes"]])
        out.append({"case": c["case"], **r, "mode_hz": float(f[np.argmin(np.abs(f - r["frequency_hz"]))])})
    for r in out:
        r["mode_change_percent"] = 100.0 * (r["mode_hz"] / out[0]["mode_hz"] - 1.0)
    return out


def test_the_readme_shows_what_the_jobs_print(jobs):
    """The README's output block of this section holds lines the two runs print (the FRF comparisons)."""
    _, _, printed = jobs
    shown = re.search(r"```text\n(.*?)```", SECTION, flags=re.S).group(1).strip().splitlines()
    assert len(shown) >= 8
    out = printed["prestress"] + printed["control"]
    for line in shown:
        assert line in out, (line, out)


def test_the_readme_peak_table_is_the_jobs(jobs):
    """The four-case table: the main resonance's mode frequency and the peak of the payload's Fx, and their
    change against K, as computed."""
    _, results, _ = jobs
    rows = re.findall(r"^\| ([^|]+?) \| ([\d.]+) Hz, ([\d.]+) N/N \|(.*?)\|$", SECTION, flags=re.M)
    main = main_resonance(results["prestress"])
    assert [r[0] for r in rows] == ["K", "K + K^g_dead", "K + K^g_follower + K^cor", "all together"]
    for (name, f, peak, change), r in zip(rows, main):
        assert f == f"{r['mode_hz']:.2f}" and peak == f"{r['magnitude']:.4g}"
        if name != "K":
            assert change.strip() == f"{r['mode_change_percent']:+.2f} % f, {r['magnitude_change_percent']:+.1f} % peak"


def test_the_readme_krr_table_is_the_jobs(jobs):
    """K_rr(theta_x) before control and the control moment stiffness per case, as the job reports them."""
    _, results, _ = jobs
    rows = re.findall(r"^\| ([^|]+?) \| (-?[\d.]+e[+-]\d+) \| ([\d.]+e[+-]\d+) \|$", SECTION, flags=re.M)
    assert len(rows) == 4
    for (_, krr, moment), case in zip(rows, results["prestress"]["cases"]):
        assert krr == f"{case['control']['krr_before'][3][3]:.4g}"
        assert moment == f"{case['control']['moment_stiffness'][3][3]:.4g}"


def test_four_prestress_cases_controlled(jobs):
    """Every case controlled: six rigid modes below 1e-4 Hz. K_rr before control: the liquids' -sum m_l a h_l
    for K and K + K^g_follower + K^cor (X'(K^g_follower + K^cor)X = 0), the exact -m a z_cg (X'MX's mass and
    c.g.) with the dead load. The main resonance of the payload's Fx lies in the band; the pressure raises it
    (frequency and peak); the dead load lowers its frequency, by less than a third of the pressure's change,
    and that of the next resonance (the boosters' bending) too."""
    _, results, _ = jobs
    r = results["prestress"]
    by = {c["name"]: c for c in r["cases"]}
    for c in r["cases"]:
        assert c["max_rigid_frequency_hz"] < 1e-4
        assert [m["type"] for m in c["modes"][:6]] == ["rigid"] * 6
    m, z_cg = r["rigid_body_mass"]["mass"][0], r["rigid_body_mass"]["cg"][2]
    krr = {k: np.array(c["control"]["krr_before"]) for k, c in by.items()}
    names = list(by)
    np.testing.assert_allclose(krr[names[1]][3, 3], -m * A * z_cg, rtol=1e-8)
    np.testing.assert_allclose(krr[names[3]], krr[names[1]], rtol=1e-9, atol=1e-9 * abs(krr[names[1]]).max())
    np.testing.assert_allclose(krr[names[2]], krr[names[0]], rtol=1e-9, atol=1e-9 * abs(krr[names[0]]).max())
    main = main_resonance(r)
    assert 30.0 < main[0]["frequency_hz"] < 54.0
    assert main[2]["mode_change_percent"] > 0 and main[2]["magnitude_change_percent"] > 0
    assert -main[2]["mode_change_percent"] / 3 < main[1]["mode_change_percent"] < 0
    second = r["comparison"]["outputs"][0]["cases"][1]["resonances"]
    booster = [x for x in second if x["reference_hz"] > main[0]["frequency_hz"] + 1.0]
    assert booster and booster[0]["frequency_change_percent"] < 0
    assert all(c["symmetric"] for c in r["cases"])          # K^cor of a closed tank is symmetric


def test_control_changes_only_the_sloshing_and_the_modes_coupled_with_them(jobs):
    """All prestress, without and with control, 1-54 Hz: two unstable pendulum modes without control, six
    rigid modes below 1e-4 Hz with it; the resonances above 20 Hz of the payload's Fx move by less than
    0.5 % (frequency and peak), while a low one (below 15 Hz, coupled with the sloshing) changes by more."""
    _, results, _ = jobs
    r = results["control"]
    free, controlled = r["cases"]
    assert sum(m["type"] == "unstable" and m["frequency_hz"] > 0.1 for m in free["modes"]) == 2
    assert controlled["max_rigid_frequency_hz"] < 1e-4
    res = r["comparison"]["outputs"][0]["cases"][1]["resonances"]
    high = [x for x in res if x["reference_hz"] > 20.0]
    low = [x for x in res if x["reference_hz"] < 15.0]
    assert high and low
    assert max(max(abs(x["frequency_change_percent"]), abs(x["magnitude_change_percent"])) for x in high) < 0.5
    assert max(abs(x["magnitude_change_percent"]) for x in low) > 1.0


def test_modal_and_direct_responses_agree_on_the_follower_case(jobs):
    """K + K^g_follower + K^cor, the viscous damping of both CB parts (coupled in the modal coordinates): the
    modal superposition with residual vectors against the direct solve per frequency, at the grid's points
    round the main resonance and at the band's ends."""
    folder, results, _ = jobs
    case = results["prestress"]["cases"][2]
    f = np.array(case["frf"]["frequency_hz"])
    out = case["frf"]["outputs"][0]
    f0 = main_resonance(results["prestress"])[2]["frequency_hz"]
    pick = sorted(np.argsort(np.abs(f - f0))[:5].tolist() + [0, len(f) - 1])
    spec = json.loads((folder / "job" / "shell_launcher_prestress.json").read_text())
    spec["cases"] = [spec["cases"][2]]
    spec["frf"].update(method="direct", frequencies={"values": f[pick].tolist()})
    spec.pop("eigen")
    path = folder / "job" / "direct.json"
    path.write_text(json.dumps(spec))
    assert main(["run", str(path), "-o", str(folder / "direct.json")]) == 0
    block = json.loads((folder / "direct.json").read_text())["cases"][0]["frf"]
    direct = block["outputs"][0]
    z_modal = (np.array(out["real"]) + 1j * np.array(out["imag"]))[pick]
    z_direct = np.array(direct["real"]) + 1j * np.array(direct["imag"])
    np.testing.assert_allclose(block["frequency_hz"], f[pick], rtol=1e-12)
    err = np.abs(z_modal - z_direct) / np.abs(z_direct).max()
    assert err.max() < 2e-3, err           # measured 8.1e-4 of the peak (the modes above 70 Hz as residual vectors)
