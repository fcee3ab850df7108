"""The `freefree` command: run, validate (and, with the service, serve / worker / submit)."""
from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from pydantic import ValidationError

import freefree
from cli.report import write_plots, write_result
from freefree.errors import InputError, SolverError
from schemas.spec_errors import spec_errors_message


def _spec_error(exc: ValidationError) -> str:
    return f"spec {spec_errors_message(exc.errors())}"


def cmd_run(args) -> int:
    from schemas.spec import parse_spec_json
    from jobs.inspect import safe_name
    from jobs.inputs import local_resolver
    from jobs.preflight import LocalCatalog, check_dofs
    from jobs.runners import run_job, to_json_ready
    spec_path = Path(args.spec)
    if not spec_path.is_file():
        raise InputError(f"{spec_path}: spec file not found")
    try:
        spec = parse_spec_json(spec_path.read_text())
    except ValidationError as exc:
        raise InputError(_spec_error(exc)) from None
    base = spec_path.resolve().parent
    check_dofs(spec, LocalCatalog(base))   # the DOF the spec names, as the service checks them, before any solve
    if spec.type in ("reduce", "liquid"):
        from jobs.stored import finish_stored
        out_dir = Path(args.out_dir) if args.out_dir else base / f"{safe_name(spec.name)}.{'cb' if spec.type == 'reduce' else 'liquid'}"
        result = _run_into(out_dir.resolve(), lambda folder: run_job(spec, local_resolver(base), output_dir=folder))
        refs = {k: {"path": _relative(Path(p), base)} for k, p in result["files"].items()}
        result = to_json_ready(finish_stored(result, refs))
        print(f"matrices written to {out_dir}", file=sys.stderr)
    else:
        shapes_dir = Path(args.shapes_dir or (Path(args.output).resolve().parent if args.output else base))
        result = to_json_ready(run_job(spec, local_resolver(base), shapes_sink=file_shapes_sink(shapes_dir, spec.name)))
    write_result(result, args.output)
    if args.plots:
        for path in write_plots(result, args.plots):
            print(f"plot written to {path}")
    return 0


MANIFEST = "freefree-files.json"


def file_shapes_sink(folder: Path, job_name: str):
    """Mode-shape downloads (eigen.shapes) as files ``<job>.<case>.shapes.bin`` in ``folder``: the same bytes
    the service serves at /v1/jobs/{id}/shapes."""
    from jobs.inspect import safe_name

    def put(index: int, case: str, blob: bytes) -> dict:
        folder.mkdir(parents=True, exist_ok=True)
        path = folder / f"{safe_name(job_name)}.{safe_name(case)}.shapes.bin"
        path.write_bytes(blob)
        print(f"mode shapes of case {case!r} written to {path}", file=sys.stderr)
        return {"file": str(path)}
    return put


def _run_into(folder: Path, run) -> dict:
    """Run a job that writes files (``run(folder)``) into a new folder inside ``folder`` (the same file
    system), and only when it succeeds move its files up, replacing those of the earlier run: a failed rerun
    leaves the earlier files (and the result JSON that points at them) as they were, and no file of its own.
    Files of the earlier run that the new one does not write go last, after every move."""
    import shutil
    import tempfile
    folder.mkdir(parents=True, exist_ok=True)
    partial = Path(tempfile.mkdtemp(prefix=".partial-", dir=folder))
    try:
        result = run(partial)
        earlier = _manifest_names(folder)
        moved = {}
        for key, path in result["files"].items():
            target = folder / Path(path).name
            os.replace(path, target)
            moved[key] = str(target)
        _remove_files(folder, set(earlier) - {Path(p).name for p in moved.values()})
        _write_manifest(folder, moved.values())
        return dict(result, files=moved)
    finally:
        shutil.rmtree(partial, ignore_errors=True)


def _manifest_names(folder: Path) -> list[str]:
    """The files an earlier ``freefree run`` wrote into ``folder`` (its manifest), [] if none."""
    manifest = folder / MANIFEST
    if not manifest.is_file():
        return []
    try:
        return [Path(str(name)).name for name in json.loads(manifest.read_text())["files"]]
    except (ValueError, KeyError, TypeError):
        raise InputError(f"{manifest}: not a freefree file list; remove it or choose another --out-dir") from None


def _remove_files(folder: Path, names) -> None:
    for name in names:
        path = folder / name                      # only files directly in the folder
        if path.is_file():
            path.unlink()


def _write_manifest(folder: Path, paths) -> None:
    names = sorted(Path(p).name for p in paths)
    (folder / MANIFEST).write_text(json.dumps({"files": names}, indent=1) + "\n")


def _relative(path: Path, base: Path) -> str:
    """``path`` relative to ``base`` where it lies below it (a later spec in that folder references it so)."""
    try:
        return str(path.resolve().relative_to(base))
    except ValueError:
        return str(path.resolve())


def cmd_example(args) -> int:
    folder = Path(args.folder)
    if args.name == "launcher":
        from cli.examples import write_launcher_job
        paths = write_launcher_job(folder, fluid_mesh=args.mesh or 3)
    elif args.name == "shell_launcher":
        from cli.examples import write_shell_launcher_job
        paths = write_shell_launcher_job(folder, fluid_mesh=args.mesh or 2)
    elif args.name == "shell_campaign":
        from cli.examples import write_shell_campaign_job
        paths = write_shell_campaign_job(folder, fluid_mesh=args.mesh or 2)
    elif args.name == "box_tank":
        from cli.examples import write_box_tank_job
        paths = {"analysis": write_box_tank_job(folder, n=args.mesh or 6)}
    else:
        from cli.validate import write_beam_example
        paths = {"analysis": write_beam_example(folder)}
    for kind, path in paths.items():
        print(f"{kind} spec: {path}")
    return 0


def cmd_nastran_cb(args) -> int:
    """A Nastran EXTSEOUT CB model (OP4 + .asm/.pch) as freefree files, checked, with its substructure entry."""
    import json

    from freefree.formats.drawing import write_drawing
    from freefree.formats.nastran import read_bulk, read_extseout_cb
    from freefree.modelcheck import check_cb
    from jobs.runners import to_json_ready
    from jobs.stored import cb_files, substructure_entry
    folder = Path(args.output)
    cb, dofs = read_extseout_cb(args.op4, args.bulk, stiffness=args.stiffness, mass=args.mass,
                                reference_point=tuple(args.point), name=args.name or Path(args.op4).stem)
    files = cb_files(cb, folder)
    drawing = read_bulk(args.bulk).drawing()          # where the bulk data has element cards
    if drawing is not None:
        files["drawing"] = folder / "drawing.csv"
        write_drawing(files["drawing"], drawing)
    refs = {k: {"path": _relative(p, folder.resolve().parent)} for k, p in files.items()}
    entry = substructure_entry({"name": cb.name, "form": "cb", "n_boundary": cb.n_boundary}, refs)
    report = {"substructure_spec": entry, "cb": cb.summary(), "check": check_cb(cb),
              "cd_frames": {str(g): cd for g, cd in dofs.boundary_cd.items()}}
    (folder / "substructure.json").write_text(json.dumps(to_json_ready(report), indent=1) + "\n")
    chk = report["check"]
    print(f"{cb.name}: {cb.n_boundary} boundary DOF, {cb.n_q} modal coordinates, rotated to basic; checks "
          f"{'ok' if chk['ok'] else 'FAILED'}; files and substructure entry in {folder}")
    for m in chk["messages"]:
        print(f"  ! {m}")
    return 0


def cmd_validate(args) -> int:
    from cli.validate import main
    return main()


def cmd_serve(args) -> int:
    from cli.commands import serve
    return serve(args.host, args.port, args.data_dir, args.concurrency)


def cmd_worker(args) -> int:
    from cli.commands import worker
    return worker(args.data_dir, args.concurrency, args.pool, args.loglevel)


def cmd_migrate_store(args) -> int:
    from cli.commands import migrate_store
    return migrate_store(args.data_dir)


def cmd_submit(args) -> int:
    from cli.commands import submit
    return submit(args.spec, args.server, args.api_key, args.output, timeout=args.timeout)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="freefree", description="ERD modal analysis of free-free models in gravity")
    p.add_argument("--version", action="version", version=f"freefree {freefree.__version__}")
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run one job (analysis, reduce or liquid) locally")
    run.add_argument("spec", help="job spec JSON (matrix paths relative to its folder)")
    run.add_argument("--out-dir", "--cb-dir", dest="out_dir", metavar="DIR",
                     help="reduce or liquid job: folder for the matrices it writes (default: <spec folder>/<job "
                     "name>.cb or .liquid); the result references them relative to the spec's folder")
    run.add_argument("-o", "--output", help="result JSON file (default: print to stdout)")
    run.add_argument("--plots", metavar="DIR", help="write an SVG plot of every FRF output (all cases) here")
    run.add_argument("--shapes-dir", metavar="DIR", help="folder for the mode-shape files of eigen.shapes "
                     "(default: the result file's folder, else the spec's)")
    run.set_defaults(func=cmd_run)
    ex = sub.add_parser("example", help="write an example's inputs and job specs into a folder")
    ex.add_argument("name", choices=["launcher", "shell_launcher", "shell_campaign", "beam", "box_tank"])
    ex.add_argument("folder")
    ex.add_argument("--mesh", type=int, default=None, help="launcher: liquid mesh density (default 3); shell_launcher, "
                    "shell_campaign: the liquids' radial elements (default 2; the tank walls follow); box_tank: "
                    "elements across the tank (default 6)")
    ex.set_defaults(func=cmd_example)
    nas = sub.add_parser("nastran-cb", help="convert a Nastran EXTSEOUT CB model (OP4 + .asm/.pch) to freefree "
                         "files with its model checks and a substructures entry")
    nas.add_argument("op4", help="the OP4 file (KAA/MAA or KXX/MXX)")
    nas.add_argument("bulk", nargs="+", help="the .asm and .pch bulk data files")
    nas.add_argument("-o", "--output", required=True, help="folder for the files; its substructure.json references "
                     "them relative to the folder's parent, where a job spec that uses them would sit")
    nas.add_argument("--stiffness", help="stiffness matrix name (default KAA, else KXX)")
    nas.add_argument("--mass", help="mass matrix name (default MAA, else MXX)")
    nas.add_argument("--name", help="substructure name (default: the OP4 file's stem)")
    nas.add_argument("--point", type=float, nargs=3, default=(0.0, 0.0, 0.0), help="reference point of the checks")
    nas.set_defaults(func=cmd_nastran_cb)
    val = sub.add_parser("validate", help="the paper's beam benchmarks, FE and semi-analytical, vs published")
    val.set_defaults(func=cmd_validate)
    srv = sub.add_parser("serve", help="the REST service (with no broker configured: also an embedded worker)")
    srv.add_argument("--host", default="127.0.0.1", help="address to bind (default: %(default)s; with no API "
                     "keys configured only a loopback address is bound)")
    srv.add_argument("--port", type=int, default=8000, help="port (default: %(default)s)")
    srv.add_argument("--data-dir", help="store directory (default: FREEFREE_DATA_DIR or ./data)")
    srv.add_argument("--concurrency", type=int, default=1, help="embedded worker processes (default 1)")
    srv.set_defaults(func=cmd_serve)
    wrk = sub.add_parser("worker", help="a Celery worker running jobs from the broker")
    wrk.add_argument("--data-dir", help="store directory shared with the API (default: FREEFREE_DATA_DIR)")
    wrk.add_argument("--concurrency", type=int, default=1, help="pool processes (default: %(default)s)")
    wrk.add_argument("--pool", choices=["prefork", "solo"], default="prefork",
                     help="prefork (default) enforces time limits and survives a killed job")
    wrk.add_argument("--loglevel", default="info", help="default: %(default)s")
    wrk.set_defaults(func=cmd_worker)
    mig = sub.add_parser("migrate-store", help="import a data directory of the file store (jobs/*.json, "
                         "matrices/, idempotency/) into the record database; safe to run again")
    mig.add_argument("--data-dir", required=True, help="the data directory (its database: FREEFREE_DATABASE_URL, "
                     "default the SQLite file in it)")
    mig.set_defaults(func=cmd_migrate_store)
    sbm = sub.add_parser("submit", help="upload a spec's files to a server, run it there, write the result")
    sbm.add_argument("spec", help="job spec JSON (matrix paths relative to its folder)")
    sbm.add_argument("--server", required=True, help="e.g. http://127.0.0.1:8000")
    sbm.add_argument("--api-key", help="default: FREEFREE_API_KEY")
    sbm.add_argument("-o", "--output", help="result JSON file (default: print to stdout)")
    sbm.add_argument("--timeout", type=float, help="give up after this many seconds")
    sbm.set_defaults(func=cmd_submit)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (InputError, SolverError) as exc:
        print(f"freefree: error: {exc}", file=sys.stderr)
        return 2
    except UnicodeDecodeError as exc:
        print(f"freefree: error: a file is not UTF-8 text ({exc.reason} at byte {exc.start})", file=sys.stderr)
        return 2
    except OSError as exc:                       # unwritable output, unreadable input
        print(f"freefree: error: {exc.strerror or exc}: {exc.filename or ''}".rstrip(": "), file=sys.stderr)
        return 2
    except Exception as exc:                     # the server's client errors (httpx), never a traceback
        if type(exc).__module__.split(".")[0] in ("httpx", "httpcore"):
            print(f"freefree: error: cannot reach the server ({type(exc).__name__}: {exc})", file=sys.stderr)
            return 2
        raise
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
