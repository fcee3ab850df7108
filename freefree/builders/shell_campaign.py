"""The shell-tank launcher as a campaign's parts: the vehicle of :mod:`freefree.builders.shell_launcher` cut
into substructures that a job reduces apart (one Craig-Bampton reduction each, side by side on the service's
workers) and that later jobs of the same owner reuse, plus the payload.

Parts (:func:`vehicle_parts`)
-----------------------------
- "LH2 tank" and "LOX tank": the tank's shell (its K, M, K^g_dead, K^g_follower and K^cor from the builder)
  with its two spiders and its liquid (:func:`freefree.fluids.merge` of that tank's wall-mesh liquid alone);
- "core": everything else of the vehicle, the core's beams (aft skirt, intertank, forward skirt and upper
  composite), the boosters with their attachments and the payload ring's arms.

The parts are the builder's own :class:`freefree.assembly.Substructure` lists grouped, so the assembly of the parts
(unreduced) is the builder's vehicle: every element, lumped mass and prestress matrix sits in exactly one part
(the spiders carry no mass, and the beam nodes the tanks hang on belong to the core's beams alone), and the
liquids act only on their own tank's wall grids.

Boundaries (:func:`part_boundaries`)
-----------------------------------
Each part's boundary is every grid it shares with another part, all six DOF: the beam nodes at the tank ends
(grids 3 and 21 for LH2, 22 and 28 for LOX; the spiders tie the rings to them), so that no DOF couples two parts
outside the boundary. The core's boundary adds what the analysis needs as physical DOF: the ERD c-set grids (the
engine node 1 and the top node 37), the booster tops (the excitation) and the payload ring (the payload's
interface), as :meth:`freefree.builders.shell_launcher.ShellLauncher.vehicle_reduce` has for the whole vehicle.

Kept modes (:data:`PART_REDUCTION`)
-----------------------------------
Each part keeps its fixed-interface modes below its cutoff: the tanks below 80 Hz (as the one-vehicle job), the
core below 200 Hz. The core's beams and boosters are the load path from the booster tops to the payload: kept to 80
Hz only (16 modes), the system's modes below 50 Hz are off the unreduced model's by up to 1.8 % (the main lateral
resonance of the payload's force by 1.2 %); to 200 Hz (44 modes, still the cheapest reduction) by at most 0.84 %
and 0.02 % (case K; the one-vehicle job: 1.5 % and 0.06 %); with all prestress both are 1.45 % off at one tank mode
(35.2 Hz), whose tank keeps its modes below 80 Hz in both. The Lanczos run asks for ``n_modes`` modes at once and
keeps those below the cutoff: ``n_modes`` must exceed the part's count below the cutoff (else the count, not the
cutoff, truncates it; a test checks the default mesh), and not by much (the run's cost grows with it). A tank's
count is one sloshing mode per surface DOF of its liquid (all below 2 Hz) and its structure's modes below the
cutoff, so a part asks for its liquids' surface DOF plus the structure's share of :data:`PART_REDUCTION`: the
structure's counts are 57, 59 and 61 (LH2 tank), 36, 39 and 39 (LOX tank) at fluid_mesh 2, 3 and 4 (16 wall
sectors; finer liquids have more sectors and more shell modes), 44 for the core.

Damping: each part's kept modes are damped by the table at their own fixed-interface frequencies and its
constraint modes not at all (:func:`freefree.substructures.reduced_cb`), so with the parts' viscous damping the
cut changes the damping of the system's modes: in the 30-54 Hz band the tanks move mostly in their constraint
modes (their ends follow the core), and the main peak of the payload's Fx is about 22 % higher than with the
one-vehicle model (same mode frequency). With a damping of the system's modes (``frf.damping.table``) the two
forms give the same peaks to their truncation (tests/test_shell_campaign_job.py).
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Mapping, Optional, Sequence

from ..assembly import Substructure, assemble
from ..fluids import merge
from ..formats.drawing import Drawing
from ..substructures import ReduceSettings, SubstructureInput
from .launcher import RING_GRIDS, _with_follower, chain_drawing
from .shell_launcher import DAMPING_TABLE, TOP_GRID, ShellLauncher

CORE = "core"
TANK_PART = "{} tank"                    # the part of a tank ("LH2" -> "LH2 tank")
# per part: (cutoff_hz, the structure's modes asked of its Lanczos run beyond one per surface DOF of its liquids,
# above its count below the cutoff; module docstring)
PART_REDUCTION = {"LH2 tank": (80.0, 68), "LOX tank": (80.0, 48), CORE: (200.0, 60)}


@dataclass(frozen=True)
class VehiclePart:
    """One part of the vehicle: its builder substructures, the liquids on its grids and, for a tank's part,
    the builder's name of that tank (its key in ``ShellLauncher.tanks``)."""

    name: str
    substructures: tuple[Substructure, ...]
    liquids: tuple = ()
    tank: Optional[str] = None

    @property
    def grids(self) -> set[int]:
        """Every grid of the part's structure (the liquids' surface grids are its own, not shared)."""
        return {int(g) for s in self.substructures for g in s.dofs.grid}


def vehicle_parts(L: ShellLauncher) -> list[VehiclePart]:
    """The tanks' parts (their order in the builder: LH2, then LOX) and the core (module docstring)."""
    tanks = [VehiclePart(TANK_PART.format(k), tuple(subs), (L.liquids[k],), tank=k)
             for k, subs in L.info["tank_parts"].items()]
    return tanks + [VehiclePart(CORE, tuple(L.info["beam_parts"]))]


def part_boundaries(L: ShellLauncher, parts: Sequence[VehiclePart]) -> dict[str, list[int]]:
    """Part name -> its boundary grids (module docstring): the grids it shares with another part, and for the
    core also the c-set grids, the booster tops and the payload ring. Sorted, each once."""
    grids = {p.name: p.grids for p in parts}
    out = {}
    for name, own in grids.items():
        shared = own & set().union(*(g for k, g in grids.items() if k != name))
        if name == CORE:
            shared |= {L.erd.cset[0][0], TOP_GRID, *L.booster_tops, *RING_GRIDS}
        out[name] = sorted(shared)
    return out


def part_input(part: VehiclePart, reduce: Optional[ReduceSettings] = None) -> SubstructureInput:
    """The part as a job's full substructure: its substructures assembled, its liquids merged onto its wall
    grids (no ``erd_point``: the walls' K^g carries the lever arm, as in the builder), every prestress matrix
    the part has (K^g by name and K^cor as "follower_correction"), its fluid set, ``reduce``."""
    asm = assemble(list(part.substructures))
    if not part.liquids:
        return SubstructureInput(part.name, asm.dofs, asm.K, asm.M, dict(asm.extra), reduce=reduce)
    m = merge(_with_follower(asm, f"shell launcher, {part.name}, dry"), list(part.liquids))
    return SubstructureInput(part.name, m.dofs, m.stiffness, m.mass,
                             {**m.geometric_stiffness, "follower_correction": m.follower_correction},
                             fluid_set=list(m.fluid_set), reduce=reduce)


def part_reduce(boundary: Sequence[int], cutoff_hz: float, n_modes: int, damping_table=DAMPING_TABLE) -> ReduceSettings:
    """CB settings of a part: every DOF of its boundary grids, the fixed-interface modes below ``cutoff_hz``
    from one Lanczos run of ``n_modes``, damped by ``damping_table`` (zeta at each mode's frequency)."""
    return ReduceSettings(boundary=[(int(g), c) for g in boundary for c in range(1, 7)], n_modes=int(n_modes),
                          cutoff_hz=float(cutoff_hz), damping_table=damping_table, reference_point=(0.0, 0.0, 0.0))


def campaign_inputs(L: ShellLauncher, reduction: Optional[Mapping[str, tuple[float, int]]] = PART_REDUCTION,
                    damping_table=DAMPING_TABLE) -> list[SubstructureInput]:
    """The campaign's substructures: the vehicle's parts (:func:`vehicle_parts`), each full and reduced in
    the job on its boundary (:func:`part_boundaries`) with ``reduction[name]`` = (cutoff_hz, the structure's
    modes asked; the part asks for its liquids' surface DOF more), and "payload" as the one-vehicle job has it.
    ``reduction`` None: the vehicle's parts are not reduced (their unreduced assembly, for checks)."""
    parts = vehicle_parts(L)
    bounds = part_boundaries(L, parts)

    def reduce(p: VehiclePart) -> Optional[ReduceSettings]:
        if reduction is None:
            return None
        cutoff_hz, structure_modes = reduction[p.name]
        sloshing = sum(lq.dofs.size for lq in p.liquids)
        return part_reduce(bounds[p.name], cutoff_hz, structure_modes + sloshing, damping_table=damping_table)
    full = L.payload.full
    pr = replace(L.payload.reduce, damping=None, damping_table=damping_table)
    return [part_input(p, reduce(p)) for p in parts] + [
        SubstructureInput("payload", full.dofs, full.K, full.M, {"dead": full.extra["dead"]}, reduce=pr)]


def part_drawings(L: ShellLauncher) -> dict[str, Drawing]:
    """Part name -> its drawing, as the one-vehicle job draws the same elements: a tank's quads, the core's
    beams and arms as lines, the payload's beams and arms."""
    out = {}
    for part in vehicle_parts(L):
        mesh = L.tanks.get(part.tank)
        out[part.name] = chain_drawing(part.substructures) if mesh is None else Drawing.of(mesh.grids[mesh.quads])
    out["payload"] = chain_drawing(L.payload.full.substructures.values())
    return out


__all__ = ["VehiclePart", "vehicle_parts", "part_boundaries", "part_input", "part_reduce", "campaign_inputs",
           "part_drawings", "PART_REDUCTION", "CORE"]
