"""The shell launcher's campaign job (``freefree example shell_campaign``: the vehicle as three parts reduced in
the job) against the one-vehicle job (``freefree example shell_launcher``) and against the same model unreduced
(the campaign's parts without ``reduce``: an independent reference, the payload's CB model aside), in the job
path (``freefree run``'s): modes below 50 Hz and the peaks of the payload's interface force.

Both jobs are Craig-Bampton truncations of one model (the tanks' modes below 80 Hz in both; the vehicle's
below 80 Hz in the one, the core's below 200 Hz in the other), so neither equals the other exactly: each is
held to its own truncation error against the unreduced model, and they to each other by the larger of the two.
The peaks are compared under a damping of the system's modes (``frf.damping.table``), the same for all three:
the parts' own modal damping lives in each part's fixed-interface modes and differs by construction
(:mod:`freefree.builders.shell_campaign`)."""
import json
from pathlib import Path

import numpy as np
import pytest

from cli.examples import write_shell_campaign_job, write_shell_launcher_job
from freefree.builders.shell_launcher import DAMPING_TABLE
from jobs.inputs import local_resolver
from jobs.runners import run_job, to_json_ready
from schemas.spec import parse_spec

pytestmark = pytest.mark.slow
CASES = (0, 3)                       # K and all prestress together, controlled


def variant(path: Path, unreduced: bool = False) -> dict:
    """The prestress spec with CASES only and the damping of the system's modes; ``unreduced``: the vehicle's
    parts without reduce (Lanczos for the modes)."""
    spec = json.loads(path.read_text())
    spec["cases"] = [spec["cases"][i] for i in CASES]
    spec["frf"]["damping"] = {"table": [list(r) for r in DAMPING_TABLE]}
    for sub in spec["substructures"]:
        sub.get("reduce", {}).pop("damping_table", None)
        if unreduced and sub["name"] != "payload":
            sub.pop("reduce")
    if unreduced:
        spec["eigen"] = {"n_modes": 160, "method": "lanczos"}
    return spec


@pytest.fixture(scope="module")
def results(tmp_path_factory) -> dict:
    """"single", "campaign" and "unreduced": the three jobs' results."""
    folder = tmp_path_factory.mktemp("shell_campaign")
    single = write_shell_launcher_job(folder / "single")["prestress"]
    campaign = write_shell_campaign_job(folder / "campaign")["prestress"]
    out = {}
    for key, path, unreduced in (("single", single, False), ("campaign", campaign, False),
                                 ("unreduced", campaign, True)):
        spec = parse_spec(variant(path, unreduced))
        out[key] = json.loads(json.dumps(to_json_ready(run_job(spec, local_resolver(path.parent)))))
    return out


def frequencies(result: dict, case: int) -> np.ndarray:
    return np.array([m["frequency_hz"] for m in result["cases"][case]["modes"]])


def peaks(result: dict, case: int) -> tuple[np.ndarray, np.ndarray]:
    """(frequencies, magnitudes) of the local maxima of |Fx| above 5 % of its largest value (each job's grid
    clusters points about its own modes, so a peak is sampled near its top)."""
    frf = result["cases"][case]["frf"]
    f, m = np.array(frf["frequency_hz"]), np.array(frf["outputs"][0]["magnitude"])
    i = [k for k in range(1, f.size - 1) if m[k] > m[k - 1] and m[k] > m[k + 1] and m[k] > 0.05 * m.max()]
    return f[i], m[i]


def test_the_campaign_reduces_each_part_in_the_job(results):
    """Four parts reduced in the job, none kept from elsewhere (``freefree run``), with the kept modes of
    PART_REDUCTION; the unreduced reference keeps its vehicle parts full."""
    subs = results["campaign"]["substructures"]
    assert list(subs) == ["LH2 tank", "LOX tank", "core", "payload"]
    assert all(s["form"] == "full, reduced in the job" and s["reused"] is False for s in subs.values())
    assert [subs[k]["cb"]["n_modes"] for k in subs] == [89, 68, 44, 10]
    assert [results["unreduced"]["substructures"][k]["form"] for k in subs] == ["full"] * 3 + [
        "full, reduced in the job"]


@pytest.mark.parametrize("case", range(len(CASES)))
def test_modes_below_50_hz_within_each_truncation(results, case):
    """The same number of modes below 50 Hz in all three (the structure's and the sloshing: over 100); each
    reduced job's are upper bounds of the unreduced ones (Rayleigh-Ritz on the same model), by at most 2 % in
    both jobs (measured: the campaign 0.84 % with K, 1.45 % with all prestress, the one-vehicle job 1.49 % and
    1.45 %; the largest with all prestress is the same tank mode at 35.2 Hz in both, its tank's modes cut at
    80 Hz in both); so the two agree to 2 %."""
    ref = frequencies(results["unreduced"], case)
    below = (ref > 1e-3) & (ref < 50.0)
    assert below.sum() > 100
    got = {k: frequencies(results[k], case)[:ref.size][below] for k in ("campaign", "single")}
    for key in ("campaign", "single"):
        rel = got[key] / ref[below] - 1.0
        assert rel.min() > -1e-9 and rel.max() < 0.02, (key, rel.min(), rel.max())
    assert np.abs(got["campaign"] / got["single"] - 1.0).max() < 0.02


@pytest.mark.parametrize("case", range(len(CASES)))
def test_payload_force_peaks_within_each_truncation(results, case):
    """The resonances of the payload's Fx over 30-54 Hz under the same damping of the system's modes: the same
    peaks in all three (the main lateral resonance near 31.4 Hz, the next near 42.3 Hz), each job's within 0.5 %
    in frequency and 1.5 % in magnitude of the unreduced model's (measured: the campaign 0.2 % and 0.8 %, the
    one-vehicle job 0.05 % and 0.9 %), each other within 1 % and 2.5 %."""
    ref_f, ref_m = peaks(results["unreduced"], case)
    assert ref_f.size >= 2 and 30.0 < ref_f[0] < 33.0              # the main lateral resonance
    got = {k: peaks(results[k], case) for k in ("campaign", "single")}
    for key, (f, m) in got.items():
        assert f.size == ref_f.size, (key, f, ref_f)
        assert np.abs(f / ref_f - 1.0).max() < 0.005, (key, f, ref_f)
        assert np.abs(m / ref_m - 1.0).max() < 0.015, (key, m, ref_m)
    (fc, mc), (fs, ms) = got["campaign"], got["single"]
    assert np.abs(fc / fs - 1.0).max() < 0.01 and np.abs(mc / ms - 1.0).max() < 0.025
