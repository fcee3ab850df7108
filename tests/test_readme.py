"""Every ```bash block of the README runs as pasted (and what it prints is what the README shows).

Each block is run by bash (-e, pipefail) in a scratch folder holding a copy of ``examples/``, with
``freefree`` on PATH running this checkout. Two edits only: the README's port 8000 becomes a free port,
and a line that starts a server (``freefree serve``, ``freefree worker``) runs in the background until the
block's checks are done. ``pip install`` is what the test run itself was installed with, and the README's
test command is this run, so those two are skipped. The scale-out block gets the tests' Redis database and a
scratch data directory in place of the shared ones it names.
"""
from __future__ import annotations

import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.service.conftest import redis_env  # noqa: F401,F811  (the fixture of the tests' Redis database)

REPO = Path(__file__).resolve().parents[1]
README = (REPO / "README.md").read_text()
BLOCKS = re.findall(r"^```bash\n(.*?)^```", README, flags=re.M | re.S)
SERVERS = re.compile(r"^(\s*freefree (serve|worker)\b[^#\n]*)(#[^\n]*)?", re.M)

pytestmark = pytest.mark.skipif(shutil.which("jq") is None or shutil.which("curl") is None,
                                reason="the README's examples need curl and jq (apt-get install -y curl jq)")


def _block(phrase: str) -> str:
    found = [b for b in BLOCKS if phrase in b]
    assert len(found) == 1, f"one README block with {phrase!r}, found {len(found)}"
    return found[0]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def scratch(tmp_path):
    """A folder with a copy of examples/ and a bin/ whose ``freefree`` runs this checkout."""
    shutil.copytree(REPO / "examples", tmp_path / "examples")
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    shim = bin_dir / "freefree"
    shim.write_text(f"#!/bin/sh\nexec {sys.executable} -m cli.main \"$@\"\n")
    shim.chmod(0o755)
    env = {k: v for k, v in os.environ.items() if not k.startswith("FREEFREE_")}
    env.update(PATH=f"{bin_dir}{os.pathsep}{env['PATH']}", PYTHONPATH=f"{REPO}{os.pathsep}{env.get('PYTHONPATH', '')}",
               FREEFREE_DATA_DIR=str(tmp_path / "data"))
    return tmp_path, env


def _run(script: str, cwd: Path, env: dict, timeout: float = 600) -> subprocess.CompletedProcess:
    """The block under bash -e -o pipefail; servers it starts are stopped when it ends (their group is
    killed), so the script's own checks must be done by then."""
    proc = subprocess.Popen(["bash", "-e", "-o", "pipefail", "-c", script], cwd=cwd, env=env, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGTERM)
            time.sleep(0.5)
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _backgrounded(block: str, port: int) -> str:
    """Servers in the background on ``port``, waited for (``/readyz``) before the next line."""
    block = block.replace("8000", str(port))

    def bg(m: re.Match) -> str:
        line = m.group(1).rstrip()
        if " serve" in line and "--port" not in line:
            line += f" --port {port}"
        return (f"{line} > server-{m.group(2)}.log 2>&1 &\n"
                f"for i in $(seq 1 150); do curl -sf http://127.0.0.1:{port}/readyz >/dev/null && break; sleep 0.2; done")
    return SERVERS.sub(bg, block)


def _serve_then(script: str, port: int) -> str:
    """Start an embedded ``freefree serve`` (as the worked example assumes) and run ``script``."""
    return _backgrounded(f"freefree serve --port {port}\n", port) + "\n" + script


def test_every_bash_block_is_run_by_a_test_here():
    phrases = ["freefree serve          #", "freefree run examples/beam_benchmark_1.json", "up() { curl",
               "FREEFREE_BROKER_URL=redis", "freefree example launcher", "freefree example shell_launcher"]
    assert len(BLOCKS) == len(phrases), "a README bash block has no test in tests/test_readme.py"
    for p in phrases:
        _block(p)


def test_setup_block_starts_the_embedded_service(scratch):
    folder, env = scratch
    port = _free_port()
    block = _block("freefree serve          #")
    lines = [ln for ln in block.splitlines() if "pytest" not in ln]          # the test command is this run
    script = re.sub(r"pip install [^&]*&& ", "", "\n".join(lines))
    script = _backgrounded(script, port) + f"\ncurl -sf http://127.0.0.1:{port}/readyz | jq -e '.status == \"ready\"'"
    r = _run(script, folder, env, timeout=120)
    assert r.returncode == 0, (r.stdout, r.stderr, (folder / "server-serve.log").read_text()[-2000:])


def test_local_run_and_validate_print_the_readme_tables(scratch):
    folder, env = scratch
    r = _run(_block("freefree run examples/beam_benchmark_1.json"), folder, env)
    assert r.returncode == 0, r.stderr
    shown = re.search(r"writes the result JSON:\n\n```\n(.*?)```", README, flags=re.S).group(1).strip().splitlines()
    for line in shown:
        assert line in r.stdout, (line, r.stdout)
    assert (folder / "result.json").is_file()


def test_curl_worked_example_gives_the_eigen_table_shown(scratch):
    folder, env = scratch
    port = _free_port()
    script = "cd examples\n" + _serve_then(_block("up() { curl").replace("8000", str(port)), port)
    r = _run(script, folder, env, timeout=300)
    assert r.returncode == 0, (r.stdout, r.stderr)
    table = re.search(r"the eigen table comes back as\n\n```\n(.*?)```", README, flags=re.S).group(1).strip()
    assert r.stdout.strip().splitlines()[-3:] == table.splitlines(), r.stdout


@pytest.mark.service
def test_scale_out_block_serves_with_redis_and_a_worker(scratch, redis_env):  # noqa: F811
    folder, env = scratch
    port = _free_port()
    block = _block("FREEFREE_BROKER_URL=redis")
    block = block.replace("redis://127.0.0.1:6379/0", redis_env["broker_url"]).replace("/shared/freefree",
                                                                                       str(folder / "shared"))
    check = (f"\ncd examples && freefree submit beam_benchmark_1.json --server http://127.0.0.1:{port} --api-key secret "
             "-o ../submitted.json")
    r = _run(_backgrounded(block, port) + check, folder, {**env, "FREEFREE_QUEUE": redis_env["queue"]}, timeout=300)
    assert r.returncode == 0, (r.stdout, r.stderr, [p.read_text()[-1500:] for p in folder.glob("server-*.log")])
    assert '"dead-controlled"' in (folder / "submitted.json").read_text()


def test_launcher_block_runs_its_three_commands(scratch):
    folder, env = scratch
    r = _run(_block("freefree example launcher"), folder, env, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (folder / "reduce.json").is_file() and (folder / "launcher.json").is_file()
    assert list((folder / "plots").glob("*.svg"))


def test_shell_launcher_block_runs_its_three_commands(scratch):
    """The shell-tank launcher's example and its two runs (what they print: tests/test_shell_launcher_job.py)."""
    folder, env = scratch
    r = _run(_block("freefree example shell_launcher"), folder, env, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    assert (folder / "shell_prestress.json").is_file() and (folder / "shell_control.json").is_file()
    assert list((folder / "shell_plots").glob("*.svg")) and list((folder / "shell_plots_control").glob("*.svg"))
