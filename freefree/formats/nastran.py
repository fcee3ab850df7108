"""Reader for the Nastran bulk data that accompanies EXTSEOUT OP4 matrices (``.asm`` / ``.pch`` files).

A Craig-Bampton model written by Nastran for coupled loads (``EXTSEOUT(ASMBULK, EXTBULK, MATOP4=...)``)
comes as an OP4 file (KAA/MAA, or KXX/MXX, ...: boundary DOF and modal SPOINTs in a-set order) plus bulk
data: the ``.asm`` file (SEBULK, SECONCT, boundary GRIDs, CORD2R, SPOINTs) and the ``.pch`` file (the
``BEGIN SUPER`` part: EXTRN, ASET/ASET1, QSET1, GRIDs, SPOINTs, DTI). This module reads the cards needed to
describe the a-set:

- GRID  ID CP X1 X2 X3 CD: the position (in coordinate system CP) and the displacement coordinate system CD
  in which the grid's six DOF are expressed in the matrices;
- CORD2R/CORD2C/CORD2S CID RID A B C: a rectangular, cylindrical or spherical system with origin A, z axis
  towards B, x axis in the plane of C (e3 = (B - A)/|B - A|, e1 = the part of C - A normal to e3,
  normalised, e2 = e3 x e1), the points given in RID's coordinates. Positions in a cylindrical system are
  (r, theta deg, z), in a spherical one (r, theta deg, phi deg); a grid's displacement directions in CD
  are e_r, e_theta, e_z (C) or e_r, e_theta, e_phi (S) at the grid's position;
- SPOINT (lists and THRU ranges), EXTRN (pairs grid/spoint id, components; 0 for a scalar point),
  ASET/ASET1, QSET1, BSET/BSET1 (components and ids, THRU ranges).

Free field (commas), small field (8-character fields) and large field (``GRID*``, 16-character fields, ``*``
continuation lines) are read; ``$`` starts a comment; text after column 72 (continuation markers) is
ignored; unknown cards are skipped. Reals may use Nastran's short exponents (``6.894+7``, ``1.-3``) and
``D`` exponents.

a-set order. The EXTRN card lists the a-set in matrix order (grids with their components, SPOINTs with 0).
Modal SPOINTs that are in the q-set (QSET1) or among the SPOINTs but not on EXTRN are appended in id order
(Nastran sorts the a-set by id, and the q-set SPOINTs of an EXTSEOUT model have the highest ids). Without
EXTRN the a-set is the ASET/ASET1 (or BSET) grid DOF followed by the q-set SPOINTs.

:func:`extseout_dofs` returns the a-set description; :meth:`ExtseoutDofs.to_basic` the transformation
u_basic = R u_cd (block-diagonal 3 x 3 direction cosines of CD per grid translation and rotation triple,
identity at SPOINTs), so K_basic = R K R' and M_basic = R M R'. :func:`read_extseout_cb` puts it all together
into a :class:`freefree.cb.CBModel`.
"""
from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import scipy.sparse as sp

from ..dofsets import DofTable
from ..errors import InputError
from .drawing import Drawing

_SHORT_EXP = re.compile(r"^([+-]?(?:\d+\.?\d*|\.\d+))([+-]\d+)$")


def parse_real(text: str, where: str = "") -> float:
    """A Nastran real: ``1.``, ``-61.25``, ``0.6E+03``, ``6.894+7`` (implicit E), ``1.0D-3``."""
    s = text.strip().upper().replace("D", "E")
    if not s:
        return 0.0
    m = _SHORT_EXP.match(s)
    if m:
        s = f"{m.group(1)}E{m.group(2)}"
    try:
        return float(s)
    except ValueError:
        raise InputError(f"{where}: cannot read {text.strip()!r} as a number") from None


def parse_int(text: str, where: str = "", default: int | None = None) -> int:
    s = text.strip()
    if not s:
        if default is None:
            raise InputError(f"{where}: an integer is required, the field is blank")
        return default
    try:
        return int(s)
    except ValueError:
        raise InputError(f"{where}: cannot read {s!r} as an integer") from None


@dataclass
class Card:
    name: str
    fields: list[str]          # data fields 1.. (field 0, the name, not included)
    source: str

    def get(self, k: int) -> str:
        """Data field k (1-based); blank beyond the end."""
        return self.fields[k - 1] if k - 1 < len(self.fields) else ""


def _split_line(line: str) -> tuple[str | None, list[str], bool]:
    """(name or None for a continuation, data fields, large-field)."""
    if "," in line:
        parts = [p.strip() for p in line.split(",")]
        head = parts[0]
        is_cont = head == "" or head.startswith("+") or head.startswith("*")
        name = None if is_cont else head.upper()
        large = bool(name and name.endswith("*"))
        return (name.rstrip("*") if name else None), parts[1:], large
    head = line[:8]
    is_cont = head.strip() == "" or head.startswith("+") or head.startswith("*")
    large = head.strip().endswith("*") or head.startswith("*")
    width = 16 if large else 8
    body = line[8:72].ljust(64)
    fields = [body[k:k + width].strip() for k in range(0, 64, width)]
    name = None if is_cont else head.strip().upper().rstrip("*")
    return name, fields, large


def read_cards(path) -> list[Card]:
    """All cards of a bulk-data file (comments, BEGIN/ENDDATA lines and blank lines skipped)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise InputError(f"{p.name}: cannot read the bulk data file ({exc.strerror})") from None
    cards: list[Card] = []
    current: Card | None = None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("$", 1)[0].rstrip("\r\n").expandtabs(8)
        if not line.strip():
            continue
        upper = line.strip().upper()
        if upper.startswith("BEGIN") or upper.startswith("ENDDATA") or upper.startswith("INCLUDE"):
            current = None
            continue
        name, fields, _ = _split_line(line)
        if name is None:
            if current is None:
                raise InputError(f"{p.name} line {lineno}: a continuation line without a card before it")
            current.fields.extend(fields)
            continue
        current = Card(name, list(fields), f"{p.name} line {lineno}")
        cards.append(current)
    return cards


def _id_list(fields: Sequence[str], where: str) -> list[int]:
    """Ids with ``THRU`` ranges, blanks skipped."""
    out: list[int] = []
    k = 0
    vals = [f.strip() for f in fields]
    while k < len(vals):
        v = vals[k]
        if not v:
            k += 1
            continue
        if v.upper() == "THRU":
            if not out or k + 1 >= len(vals):
                raise InputError(f"{where}: THRU without a range start and end")
            end = parse_int(vals[k + 1], where)
            start = out[-1]
            if end < start:
                raise InputError(f"{where}: THRU range {start} THRU {end} runs backwards")
            out.extend(range(start + 1, end + 1))
            k += 2
            continue
        out.append(parse_int(v, where))
        k += 1
    return out


def _components(text: str, where: str) -> list[int]:
    s = text.strip()
    if s in ("", "0"):
        return [0]
    if not s.isdigit() or any(c not in "123456" for c in s):
        raise InputError(f"{where}: components {s!r} must be digits 1-6 (or 0 for a scalar point)")
    return sorted({int(c) for c in s})


@dataclass
class Coord:
    """A coordinate system in basic: origin, axes (columns e1 e2 e3) and kind (R, C or S)."""

    cid: int
    origin: np.ndarray       # basic
    axes: np.ndarray         # 3 x 3, columns e1 e2 e3 in basic
    kind: str = "R"          # R rectangular, C cylindrical (r, theta deg, z), S spherical (r, theta deg, phi deg)

    def local_xyz(self, v: np.ndarray) -> np.ndarray:
        """Rectangular coordinates in the system's own axes of a point given in its coordinates:
        C: (r cos theta, r sin theta, z); S: (r sin theta cos phi, r sin theta sin phi, r cos theta)."""
        v = np.asarray(v, dtype=float)
        if self.kind == "C":
            t = np.radians(v[1])
            return np.array([v[0] * np.cos(t), v[0] * np.sin(t), v[2]])
        if self.kind == "S":
            t, f = np.radians(v[1]), np.radians(v[2])
            return v[0] * np.array([np.sin(t) * np.cos(f), np.sin(t) * np.sin(f), np.cos(t)])
        return v

    def to_basic(self, v: np.ndarray) -> np.ndarray:
        """A point given in this system's coordinates, in basic."""
        return self.origin + self.axes @ self.local_xyz(v)

    def axes_at(self, p_basic: np.ndarray) -> np.ndarray:
        """Direction cosines (columns, in basic) of the displacement directions at a point: e1 e2 e3 for R;
        e_r, e_theta, e_z for C; e_r, e_theta, e_phi for S (Nastran's conventions; theta = 0 on the axis)."""
        if self.kind == "R":
            return self.axes
        x, y, z = self.axes.T @ (np.asarray(p_basic, dtype=float) - self.origin)
        f = np.arctan2(y, x)
        if self.kind == "C":
            local = np.array([[np.cos(f), -np.sin(f), 0.0], [np.sin(f), np.cos(f), 0.0], [0.0, 0.0, 1.0]])
        else:
            t = np.arctan2(np.hypot(x, y), z)
            local = np.array([[np.sin(t) * np.cos(f), np.cos(t) * np.cos(f), -np.sin(f)],
                              [np.sin(t) * np.sin(f), np.cos(t) * np.sin(f), np.cos(f)],
                              [np.cos(t), -np.sin(t), 0.0]])
        return self.axes @ local


@dataclass
class BulkData:
    grids: dict = field(default_factory=dict)      # id -> (cp, xyz in cp, cd)
    coords: dict = field(default_factory=dict)     # cid -> (rid, A, B, C) as read
    spoints: set = field(default_factory=set)
    extrn: list = field(default_factory=list)      # (id, [components])
    aset: list = field(default_factory=list)       # (id, [components])
    bset: list = field(default_factory=list)
    qset: list = field(default_factory=list)       # ids
    elements: list = field(default_factory=list)   # grid ids of each element card (for drawing)
    sources: list = field(default_factory=list)
    _resolved: dict = field(default_factory=dict)

    def coord(self, cid: int, where: str = "") -> Coord:
        """Coordinate system cid in basic (CORD2R/C/S chains resolved: A, B, C are points in RID's
        coordinates)."""
        if cid == 0:
            return Coord(0, np.zeros(3), np.eye(3))
        if cid in self._resolved:
            return self._resolved[cid]
        if cid not in self.coords:
            raise InputError(f"{where}: coordinate system {cid} is not defined (no CORD2R/C/S {cid} in "
                             f"{', '.join(self.sources)})")
        kind, rid, a, b, c = self.coords[cid]
        self._resolved[cid] = None  # cycle guard
        ref = self.coord(rid, f"coordinate system {cid}") if rid else Coord(0, np.zeros(3), np.eye(3))
        if ref is None:
            raise InputError(f"coordinate system {cid}: circular reference through {rid}")
        A, B, C = (ref.to_basic(v) for v in (a, b, c))
        e3 = B - A
        if np.linalg.norm(e3) == 0:
            raise InputError(f"{kind} {cid}: points A and B coincide")
        e3 = e3 / np.linalg.norm(e3)
        e1 = (C - A) - np.dot(C - A, e3) * e3
        if np.linalg.norm(e1) == 0:
            raise InputError(f"{kind} {cid}: point C lies on the z axis")
        e1 = e1 / np.linalg.norm(e1)
        co = Coord(cid, A, np.column_stack([e1, np.cross(e3, e1), e3]), kind[-1])
        self._resolved[cid] = co
        return co

    def drawing(self) -> Drawing | None:
        """The element cards' grids as a drawing (None without element cards)."""
        return Drawing.of(self.elements) if self.elements else None

    def position(self, gid: int) -> np.ndarray:
        if gid not in self.grids:
            raise InputError(f"grid {gid} has no GRID card in {', '.join(self.sources)}")
        cp, xyz, _ = self.grids[gid]
        return self.coord(cp, f"GRID {gid} CP").to_basic(xyz)

    def displacement_axes(self, gid: int) -> np.ndarray:
        """3 x 3 direction cosines of the grid's CD system at the grid, in basic (columns)."""
        _, _, cd = self.grids[gid]
        return self.coord(cd, f"GRID {gid} CD").axes_at(self.position(gid))


# element cards whose grids a viewer draws: (first grid field, last grid field), 1-based data fields; a blank
# grid field (a grounded spring, a triangle's missing corner) ends the list
ELEMENT_GRIDS = {"CBAR": (3, 4), "CBEAM": (3, 4), "CROD": (3, 4), "CTUBE": (3, 4), "CBUSH": (3, 4),
                 "CONROD": (2, 3), "RBAR": (2, 3), "CELAS1": (3, 3), "CELAS2": (3, 3), "CQUAD4": (3, 6),
                 "CQUAD8": (3, 6), "CQUADR": (3, 6), "CSHEAR": (3, 6), "CTRIA3": (3, 5), "CTRIA6": (3, 5),
                 "CTRIAR": (3, 5)}
_SPRING_SECOND = {"CELAS1": 5, "CELAS2": 5}        # G2 of a spring sits after its component field


def _element_grids(card: Card, where: str) -> list[int]:
    first, last = ELEMENT_GRIDS[card.name]
    fields = list(range(first, last + 1)) + ([_SPRING_SECOND[card.name]] if card.name in _SPRING_SECOND else [])
    ids = []
    for k in fields:
        if not card.get(k).strip():
            break
        ids.append(parse_int(card.get(k), where))
    return ids


def read_bulk(paths: Iterable) -> BulkData:
    """Read GRID, CORD2R/C/S, SPOINT, EXTRN, ASET/ASET1, BSET/BSET1 and QSET1 cards from the files, and the
    grids of the element cards in :data:`ELEMENT_GRIDS` (RBE2: lines from its independent grid)."""
    bd = BulkData()
    if isinstance(paths, (str, Path)):
        paths = [paths]
    for path in paths:
        bd.sources.append(Path(path).name)
        for card in read_cards(path):
            w = f"{card.source} ({card.name})"
            if card.name == "GRID":
                gid = parse_int(card.get(1), w)
                cp = parse_int(card.get(2), w, 0)
                xyz = np.array([parse_real(card.get(k), w) for k in (3, 4, 5)])
                cd = parse_int(card.get(6), w, 0)
                if gid in bd.grids:
                    old = bd.grids[gid]
                    if old[0] != cp or old[2] != cd or np.any(np.abs(old[1] - xyz) > 1e-9 * (1 + np.abs(xyz))):
                        raise InputError(f"{w}: grid {gid} is defined twice with different data "
                                         f"(CP {old[0]}, {old[1].tolist()}, CD {old[2]} and CP {cp}, "
                                         f"{xyz.tolist()}, CD {cd})")
                bd.grids[gid] = (cp, xyz, cd)
            elif card.name in ("CORD2R", "CORD2C", "CORD2S"):
                vals = card.fields + [""] * 11
                cid = parse_int(vals[0], w)
                rid = parse_int(vals[1], w, 0)
                pts = [np.array([parse_real(vals[k], w) for k in range(s, s + 3)]) for s in (2, 5, 8)]
                bd.coords[cid] = (card.name, rid, *pts)
            elif card.name == "SPOINT":
                bd.spoints.update(_id_list(card.fields, w))
            elif card.name == "EXTRN":
                f = card.fields
                for k in range(0, len(f) - 1, 2):
                    if f[k].strip():
                        bd.extrn.append((parse_int(f[k], w), _components(f[k + 1], w)))
            elif card.name in ("ASET", "BSET"):
                f = card.fields
                target = bd.aset if card.name == "ASET" else bd.bset
                for k in range(0, len(f) - 1, 2):
                    if f[k].strip():
                        target.append((parse_int(f[k], w), _components(f[k + 1], w)))
            elif card.name in ("ASET1", "BSET1"):
                comps = _components(card.get(1), w)
                target = bd.aset if card.name == "ASET1" else bd.bset
                for gid in _id_list(card.fields[1:], w):
                    target.append((gid, comps))
            elif card.name == "QSET1":
                bd.qset.extend(_id_list(card.fields[1:], w))
            elif card.name in ELEMENT_GRIDS:
                ids = _element_grids(card, w)
                if len(ids) >= 2:
                    bd.elements.append(ids)
            elif card.name == "RBE2":
                gn = parse_int(card.get(2), w)
                gms = [f for f in card.fields[3:] if f.strip().isdigit() or f.strip().upper() == "THRU"]
                bd.elements += [[gn, gm] for gm in _id_list(gms, w)]
    return bd


@dataclass
class ExtseoutDofs:
    """The a-set of an EXTSEOUT model in matrix order."""

    ids: np.ndarray           # grid or spoint id per a-set row
    components: np.ndarray    # 1..6, 0 for a scalar (modal) point
    bulk: BulkData

    @property
    def physical_rows(self) -> np.ndarray:
        return np.flatnonzero(self.components > 0)

    @property
    def modal_rows(self) -> np.ndarray:
        return np.flatnonzero(self.components == 0)

    @property
    def boundary(self) -> DofTable:
        """The physical (boundary) DOF in matrix order, at their basic positions (components in CD)."""
        r = self.physical_rows
        if r.size == 0:
            raise InputError("EXTSEOUT bulk data: the a-set has no grid DOF (no boundary)")
        xyz = np.array([self.bulk.position(int(g)) for g in self.ids[r]])
        return DofTable(self.ids[r], self.components[r], xyz)

    @property
    def boundary_cd(self) -> dict:
        """grid -> CD id of the boundary grids."""
        return {int(g): int(self.bulk.grids[int(g)][2]) for g in np.unique(self.ids[self.physical_rows])}

    def to_basic(self) -> sp.csr_matrix:
        """R with u_basic = R u_cd over the a-set (see the module docstring)."""
        n = self.ids.size
        R = sp.lil_matrix((n, n))
        rows_of: dict[tuple[int, int], int] = {(int(g), int(c)): k for k, (g, c) in
                                               enumerate(zip(self.ids, self.components)) if c > 0}
        for k in self.modal_rows:
            R[k, k] = 1.0
        done: set = set()
        for (g, c), k in rows_of.items():
            if g in done:
                continue
            done.add(g)
            T = self.bulk.displacement_axes(g)
            for base in (1, 4):
                trip = [rows_of.get((g, base + j)) for j in range(3)]
                if all(t is None for t in trip):
                    continue
                if np.allclose(T, np.eye(3)):
                    for t in trip:
                        if t is not None:
                            R[t, t] = 1.0
                    continue
                if any(t is None for t in trip):
                    raise InputError(f"grid {g}: its DOF are in coordinate system CD "
                                     f"{self.bulk.grids[g][2]} but not all of components "
                                     f"{base}{base + 1}{base + 2} are in the a-set, so they cannot be "
                                     "rotated to the basic frame")
                for a in range(3):
                    for b in range(3):
                        R[trip[a], trip[b]] = T[a, b]
        return R.tocsr()


def extseout_dofs(bulk: BulkData, n_expected: int | None = None) -> ExtseoutDofs:
    """The a-set in matrix order from EXTRN (or ASET/BSET + q-set SPOINTs), checked against the size."""
    ids: list[int] = []
    comps: list[int] = []
    seen: set = set()

    def add(gid: int, cs: list[int]):
        for c in cs:
            if c == 0 and gid not in bulk.spoints and gid in bulk.grids:
                raise InputError(f"EXTRN/ASET: id {gid} is a grid listed with component 0")
            key = (gid, c)
            if key in seen:
                continue
            seen.add(key)
            ids.append(gid), comps.append(c)

    source = bulk.extrn if bulk.extrn else (bulk.aset or bulk.bset)
    if not source:
        raise InputError(f"EXTSEOUT bulk data ({', '.join(bulk.sources)}): no EXTRN, ASET or BSET card; "
                         "the a-set cannot be read")
    for gid, cs in source:
        if cs != [0] and gid not in bulk.grids:
            raise InputError(f"EXTRN/ASET: grid {gid} has no GRID card in {', '.join(bulk.sources)}")
        add(gid, cs)
    modal_extra = sorted((set(bulk.qset) | set(bulk.spoints)) - {g for g, c in seen if c == 0})
    for sid in modal_extra:
        add(sid, [0])
    out = ExtseoutDofs(np.asarray(ids, dtype=np.int64), np.asarray(comps, dtype=np.int64), bulk)
    if n_expected is not None and out.ids.size != n_expected:
        raise InputError(f"EXTSEOUT bulk data ({', '.join(bulk.sources)}): the a-set has {out.ids.size} DOF "
                         f"({out.physical_rows.size} grid DOF + {out.modal_rows.size} SPOINTs) but the "
                         f"matrices are {n_expected} square")
    return out


def read_extseout_cb(op4_path, bulk_paths, *, stiffness: str | None = None, mass: str | None = None,
                     basic: bool = True, reference_point=(0.0, 0.0, 0.0), name: str = ""):
    """A :class:`freefree.cb.CBModel` from an EXTSEOUT OP4 file and its .asm/.pch bulk data.

    The matrices are KAA/MAA, else KXX/MXX (or the names given). With ``basic`` the grid DOF are rotated
    from their CD systems to the basic frame (K_basic = R K R'), so geometric rigid-body vectors apply.
    Rows are reordered to boundary DOF first, then the modal SPOINTs, if they are not already.
    Returns (cb_model, ExtseoutDofs).
    """
    from ..cb import cb_from_matrices
    from .op4 import read_op4

    mats = {m.name.strip().upper(): m.matrix for m in read_op4(op4_path)}

    def pick(given, options):
        names = [given.upper()] if given else options
        for nm in names:
            if nm in mats:
                return nm
        raise InputError(f"{Path(op4_path).name}: none of the matrices {names} is in the file "
                         f"(have {sorted(mats)})")

    kname, mname = pick(stiffness, ["KAA", "KXX"]), pick(mass, ["MAA", "MXX"])
    K = mats[kname].toarray() if sp.issparse(mats[kname]) else np.asarray(mats[kname])
    M = mats[mname].toarray() if sp.issparse(mats[mname]) else np.asarray(mats[mname])
    if K.shape != M.shape or K.shape[0] != K.shape[1]:
        raise InputError(f"{Path(op4_path).name}: {kname} {K.shape} and {mname} {M.shape} must be square and equal")
    dofs = extseout_dofs(read_bulk(bulk_paths), K.shape[0])
    if basic:
        R = dofs.to_basic().toarray()
        K, M = R @ K @ R.T, R @ M @ R.T
    order = np.concatenate([dofs.physical_rows, dofs.modal_rows])
    K, M = K[np.ix_(order, order)], M[np.ix_(order, order)]
    cb = cb_from_matrices(K, M, dofs.boundary, reference_point=reference_point,
                          name=name or Path(op4_path).stem)
    return cb, dofs


__all__ = ["Card", "BulkData", "ExtseoutDofs", "read_cards", "read_bulk", "extseout_dofs",
           "read_extseout_cb", "parse_real", "parse_int"]
