"""The matrices a reduce or liquid job writes, as files (the CLI) and as the owner's stored matrices (the
service), and the ``substructures`` entry a later job pastes in to use them."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from freefree import analysis
from freefree.cb import MODAL_GRID_BASE, CBModel
from freefree.dofsets import DofTable
from freefree.formats.matrices import sha256_file
from freefree.substructures import VISCOUS, cb_damping
from jobs.access import check_room
from jobs.inspect import inspect_file
from jobs.store import Store



def cb_files(cb: CBModel, folder: Path) -> dict[str, Path]:
    """Write a CB model as files a later job references (``"form": "cb"``): the DOF table (boundary DOF,
    then one scalar point per modal coordinate at the reference point), K, M, each reduced K^g and the
    viscous damping (CB form, .npy), and the recovery matrix DTM (u_o = DTM x) with its DOF table."""
    folder.mkdir(parents=True, exist_ok=True)
    q = cb.modal_dofs(MODAL_GRID_BASE + 1)
    dofs = DofTable(np.concatenate([cb.boundary.grid, q.grid]), np.concatenate([cb.boundary.component, q.component]),
                    np.vstack([cb.boundary.xyz, q.xyz]))
    files = {"dof_table": folder / "dof_table.csv"}
    files["dof_table"].write_text(dofs.to_csv())

    def save(key: str, fname: str, A) -> None:
        files[key] = folder / fname
        np.save(files[key], np.ascontiguousarray(A, dtype=float), allow_pickle=False)
    save("stiffness", "stiffness.npy", cb.K)
    save("mass", "mass.npy", cb.M)
    for k, A in sorted(cb.extra.items()):
        if k == analysis.CORRECTION:
            save(k, f"{k}.npy", A)
        elif k != VISCOUS:
            save(f"geometric_stiffness.{k}", f"geometric_stiffness_{k}.npy", A)
    B = cb_damping(cb)
    if B is not None:
        save("damping", "damping.npy", B)
    if cb.dtm is not None and cb.output_dofs is not None and cb.output_dofs.size:
        save("dtm", "dtm.npy", cb.dtm)
        files["dtm_dofs"] = folder / "dtm_dofs.csv"
        files["dtm_dofs"].write_text(cb.output_dofs.to_csv())
    if cb.rigid_q is not None:               # a liquid: its modal coordinates move with the rigid motions
        save("modal_rigid", "modal_rigid.npy", cb.rigid_q)
    return files


def substructure_entry(template: dict, refs: dict[str, dict]) -> dict:
    """The ``substructures`` entry of a later job that uses stored matrices: ``template`` (name, form, ...)
    plus the references (key -> {"id"} or {"path"}) of the DOF table, mass, stiffness, K^g and damping."""
    sub = dict(template, dof_table=refs["dof_table"], mass=refs["mass"], stiffness=refs["stiffness"])
    kg = {k[len("geometric_stiffness."):]: v for k, v in refs.items() if k.startswith("geometric_stiffness.")}
    if kg:
        sub["geometric_stiffness"] = kg
    for key in (analysis.CORRECTION, "damping", "erd_stiffness", "dtm", "dtm_dofs", "modal_rigid", "fluid_block",
                "structure_block", "drawing"):
        if key in refs:
            sub[key] = refs[key]
    return sub


def finish_stored(result: dict, refs: dict[str, dict]) -> dict:
    """A reduce or liquid job's result once its files are stored: ``matrices`` (key -> reference: an id in
    the service, a path for the CLI) and ``substructure_spec``, the entry a later job pastes in."""
    out = {k: v for k, v in result.items() if k not in ("files", "substructure_template")}
    out["matrices"] = refs
    out["substructure_spec"] = substructure_entry(result["substructure_template"],
                                                  {k: {kk: vv for kk, vv in v.items() if kk in ("id", "path")}
                                                   for k, v in refs.items()})
    return out



def store_cb_files(store: Store, owner: str, job_id: str, label: str, files: dict[str, str],
                   max_stored_bytes: int = 0) -> dict[str, dict]:
    """Store the files a reduce or liquid job wrote as the owner's matrices (moved into the store, described
    by the same inspector as uploads, tagged with the job as ``source_job``), within the owner's
    ``max_stored_bytes`` (0: no limit); key -> {"id", "name", "shape", "sha256"}."""
    size = sum(Path(p).stat().st_size for p in files.values())
    check_room(store, owner, size, max_stored_bytes, f"the job's {len(files)} matrices ({size} bytes)")
    refs = {}
    for key, name in files.items():
        path = Path(name)
        fmt = {".csv": "csv", ".npz": "npz"}.get(path.suffix, "npy")
        entry = inspect_file(path, fmt, f"{label} {key}", max_entries=1 << 62, out_prefix=path)[0]
        entry.pop("source")
        meta = store.add_matrix(owner, {**entry, "sha256": sha256_file(path), "upload_name": path.name,
                                        "source_job": job_id}, path, move=True)
        refs[key] = {"id": meta["id"], "name": meta["name"], "shape": meta["shape"], "sha256": meta["sha256"]}
    return refs

