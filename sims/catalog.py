"""The objects of the dissertation's tasks, with real sizes and procedural shapes.

Breakfast objects (3.4), assembly parts and tools (Table 4.1, Fig. 4.8; Table 5.4). Sizes are the
bounding box [m] (x, y, z) of the object standing in its base frame (origin at the centre of its
base, z up); ``grip`` is where the hand holds a tool or a part, in that frame [m]. :func:`shapes`
gives each object as a few primitives (a hammer is a handle and a head, a bolt a shaft and a
head), which the renderer draws and the robot world will collide with.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class CatalogObject:
    name: str
    kind: str                                 # "breakfast" | "part" | "tool"
    size: tuple[float, float, float]          # [m] bounding box in the object's base frame
    color: tuple[int, int, int]               # RGB 0-255, for the renderer
    grip: tuple[float, float, float] = (0.0, 0.0, 0.0)   # [m] where the hand holds it
    symmetric: bool = False                   # rotationally symmetric about z (2 template views)


CATALOG: dict[str, CatalogObject] = {o.name: o for o in (
    # breakfast (3.4)
    CatalogObject("bowl", "breakfast", (0.15, 0.15, 0.07), (230, 230, 220), symmetric=True),
    CatalogObject("milk box", "breakfast", (0.07, 0.07, 0.20), (240, 240, 250), (0, 0, 0.12)),
    CatalogObject("coffee can", "breakfast", (0.10, 0.10, 0.13), (120, 70, 30), (0, 0, 0.07), True),
    CatalogObject("cup", "breakfast", (0.10, 0.08, 0.10), (200, 30, 30), (0, 0, 0.05), True),
    CatalogObject("cereal box", "breakfast", (0.19, 0.07, 0.28), (240, 200, 40), (0, 0, 0.15)),
    # assembly parts (Tables 4.1, 5.4)
    CatalogObject("bolt", "part", (0.018, 0.018, 0.06), (170, 170, 175), (0, 0, 0.05), True),
    CatalogObject("nut", "part", (0.02, 0.02, 0.01), (160, 160, 165), (0, 0, 0.005), True),
    CatalogObject("screw", "part", (0.012, 0.012, 0.05), (190, 190, 150), (0, 0, 0.045), True),
    CatalogObject("red board", "part", (0.12, 0.08, 0.02), (200, 40, 40)),
    CatalogObject("blue board", "part", (0.14, 0.06, 0.02), (40, 60, 200)),
    CatalogObject("long board", "part", (0.30, 0.05, 0.02), (190, 150, 90)),
    # tools (Table 4.1)
    CatalogObject("hammer", "tool", (0.30, 0.03, 0.09), (90, 60, 40), (-0.10, 0, 0.015)),
    CatalogObject("screwdriver", "tool", (0.20, 0.03, 0.03), (230, 200, 20), (-0.06, 0, 0.015)),
    CatalogObject("wrench", "tool", (0.18, 0.04, 0.01), (150, 150, 160), (-0.07, 0, 0.005)),
    CatalogObject("saw", "tool", (0.45, 0.02, 0.12), (180, 180, 190), (-0.18, 0, 0.08)),
    CatalogObject("drill", "tool", (0.24, 0.07, 0.20), (30, 120, 200), (-0.05, 0, 0.08)),
    CatalogObject("wood planer", "tool", (0.25, 0.06, 0.10), (200, 90, 40), (-0.05, 0, 0.07)),
    CatalogObject("G clamp", "tool", (0.15, 0.02, 0.20), (60, 60, 60), (0, 0, 0.15)),
)}


@dataclass(frozen=True)
class Primitive:
    """A box (``dims`` = full extents x, y, z) or a cylinder (``dims`` = radius, length, and the
    axis it lies along: 'x' or 'z'), centred at ``at`` in the object's base frame [m]."""

    kind: str
    dims: tuple
    at: tuple[float, float, float]
    color: tuple[int, int, int]


STEEL, WOOD, BLACK = (165, 165, 172), (150, 100, 55), (40, 40, 40)

#: Square through-holes of the boards [m, board frame] (5.4.3: "inserts ... a square bolt into a
#: hole on the base board"; Table 5.4 puts the bolt at D_x = 43 mm and the screw at −30 mm). The
#: red board's two holes are not symmetric about its centre, so the board, like the real one,
#: has no 180° twin; the blue board's are.
HOLES = {"red board": ((0.043, 0.0), (-0.03, 0.0)), "blue board": ((0.04, 0.0), (-0.04, 0.0)),
         "long board": ((0.1, 0.0), (-0.1, 0.0))}
HOLE_SIZE = 0.012   # [m] side of a square hole


def _board(size, holes, color) -> tuple[Primitive, ...]:
    """A board of ``size`` with square through-holes at ``holes`` (x, y), made of boxes: full-width
    slabs between the holes, and beside each hole the two strips that frame it."""
    sx, sy, sz = size
    h = HOLE_SIZE / 2
    out, x0 = [], -sx / 2
    for hx, hy in sorted(holes):
        out.append(((x0, hx - h), (-sy / 2, sy / 2)))
        out += [((hx - h, hx + h), (-sy / 2, hy - h)), ((hx - h, hx + h), (hy + h, sy / 2))]
        x0 = hx + h
    out.append(((x0, sx / 2), (-sy / 2, sy / 2)))
    return tuple(Primitive("box", (xb - xa, yb - ya, sz), ((xa + xb) / 2, (ya + yb) / 2, sz / 2),
                           color) for (xa, xb), (ya, yb) in out if xb - xa > 1e-6 and yb - ya > 1e-6)


def shapes(name: str) -> tuple[Primitive, ...]:
    """The primitives that make up object ``name`` (a single box or cylinder by default)."""
    o = get(name)
    c = o.color
    custom = {
        "hammer": (Primitive("box", (0.26, 0.025, 0.025), (-0.02, 0, 0.0125), WOOD),
                   Primitive("box", (0.035, 0.03, 0.09), (0.125, 0, 0.045), STEEL)),
        "screwdriver": (Primitive("cyl", (0.015, 0.10, "x"), (-0.05, 0, 0.015), c),
                        Primitive("cyl", (0.003, 0.10, "x"), (0.05, 0, 0.015), STEEL)),
        "wrench": (Primitive("box", (0.13, 0.016, 0.008), (0, 0, 0.004), c),
                   Primitive("box", (0.025, 0.04, 0.01), (0.0775, 0, 0.005), c),
                   Primitive("box", (0.025, 0.035, 0.01), (-0.0775, 0, 0.005), c)),
        "saw": (Primitive("box", (0.33, 0.002, 0.10), (0.06, 0, 0.05), c),
                Primitive("box", (0.12, 0.025, 0.12), (-0.165, 0, 0.06), WOOD)),
        "drill": (Primitive("box", (0.20, 0.06, 0.07), (0.0, 0, 0.165), c),
                  Primitive("box", (0.05, 0.05, 0.13), (-0.05, 0, 0.065), BLACK),
                  Primitive("cyl", (0.012, 0.04, "x"), (0.12, 0, 0.165), STEEL)),
        "wood planer": (Primitive("box", (0.25, 0.06, 0.05), (0, 0, 0.025), c),
                        Primitive("cyl", (0.02, 0.05, "z"), (0.07, 0, 0.075), BLACK),
                        Primitive("box", (0.05, 0.03, 0.05), (-0.08, 0, 0.075), BLACK)),
        "G clamp": (Primitive("box", (0.02, 0.02, 0.20), (-0.065, 0, 0.10), c),
                    Primitive("box", (0.13, 0.02, 0.02), (0.0, 0, 0.19), c),
                    Primitive("box", (0.13, 0.02, 0.02), (0.0, 0, 0.01), c),
                    Primitive("cyl", (0.006, 0.14, "z"), (0.05, 0, 0.11), STEEL)),
        # 5.4.3's "square bolt": a square head (so a turn of the wrench shows, Eq. 5.15) on a
        # round shaft
        "bolt": (Primitive("cyl", (0.005, 0.052, "z"), (0, 0, 0.026), c),
                 Primitive("box", (0.018, 0.018, 0.008), (0, 0, 0.056), c)),
        "screw": (Primitive("cyl", (0.003, 0.044, "z"), (0, 0, 0.022), c),
                  Primitive("cyl", (0.006, 0.006, "z"), (0, 0, 0.047), c)),
        "cup": (Primitive("cyl", (0.04, 0.10, "z"), (0, 0, 0.05), c),
                Primitive("box", (0.02, 0.008, 0.06), (-0.048, 0, 0.05), c)),
    }
    if name in custom:
        return custom[name]
    if name in HOLES:
        return _board(o.size, HOLES[name], c)
    sx, sy, sz = o.size
    if o.symmetric:
        return (Primitive("cyl", (sx / 2, sz, "z"), (0, 0, sz / 2), c),)
    return (Primitive("box", (sx, sy, sz), (0, 0, sz / 2), c),)


def get(name: str) -> CatalogObject:
    """The catalog entry ``name``; a ValueError listing the catalog if there is none."""
    try:
        return CATALOG[name]
    except KeyError:
        raise ValueError(f"object {name!r} is not in the catalog "
                         f"({', '.join(sorted(CATALOG))})") from None
