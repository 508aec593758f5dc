"""Traffic-element meshes of the render world: light heads (housing, lamps, mast and pole) and
road signs (panel, arrow / prohibition symbol, post).

A light head's face is exactly its ``TrafficElement`` panel. Lamps are the only per-frame part:
one emissive mesh per colour (red, yellow, green) with one quad per head; :func:`lamp_vertices`
moves a lamp that is off ``LAMP_HIDE`` behind the face, inside the housing. A dark
(non-emissive) lamp quad is always there. World frame, metres.
"""

from __future__ import annotations

import math

import numpy as np
from shapely.geometry import Point

from simdata.records import TEAttribute, TrafficElement
from simdata.render.meshes import POLE_SIZE, box_between, oriented_box, strip
from simdata.render.road import MARKING_LIFT
from simdata.roadmap import light_attribute

HOUSING_DEPTH = 0.3
SIGN_DEPTH = 0.04
LAMP_LIFT = 0.012
LAMP_HIDE = 0.1
LAMP_RADIANCE = {TEAttribute.RED: (40.0, 2.0, 1.0), TEAttribute.YELLOW: (40.0, 22.0, 1.0),
                 TEAttribute.GREEN: (2.0, 35.0, 12.0)}
LAMP_ORDER = (TEAttribute.RED, TEAttribute.YELLOW, TEAttribute.GREEN)  # top to bottom


def panel_frame(te: TrafficElement):
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(te.normal, up)
    right /= np.linalg.norm(right)
    return right, up


def light_parts(te: TrafficElement, road_union, ground_z) -> tuple[list, list, list]:
    """(housing, dark lamps, poles) meshes of one light head."""
    right, up = panel_frame(te)
    housing = oriented_box(te.center - te.normal * (HOUSING_DEPTH / 2), right,
                           (te.width, HOUSING_DEPTH, te.height))
    lamps = [lamp_quad(te, k, lift=LAMP_LIFT * 0.5) for k in range(3)]
    # mast: from the top of the head sideways (to the right of the approach) to a pole off the road
    top = te.center - te.normal * (HOUSING_DEPTH / 2) + up * (te.height / 2 + POLE_SIZE / 2)
    reach = 2.0
    while reach < 40.0 and road_union is not None and road_union.contains(Point(*(top + right * reach)[:2])):
        reach += 0.5
    reach += 1.0
    foot = top + right * reach
    poles = [box_between(top - right * 0.1, foot + right * POLE_SIZE / 2),
             box_between(np.array([foot[0], foot[1], ground_z(foot) - 0.1]), foot + up * POLE_SIZE / 2)]
    return [housing], lamps, poles


def lamp_quad(te: TrafficElement, slot: int, lift: float) -> tuple[np.ndarray, np.ndarray]:
    """Square lamp ``slot`` (0 top .. 2 bottom) on the face of a light head, ``lift`` along the normal."""
    right, up = panel_frame(te)
    side = 0.7 * min(te.width, te.height / 3)
    c = te.center + up * (te.height / 3) * (1 - slot) + te.normal * lift
    h = side / 2
    v = np.stack([c - right * h - up * h, c + right * h - up * h, c + right * h + up * h, c - right * h + up * h])
    return v, np.array([[0, 1, 2], [0, 2, 3]])


ARROWS = {  # attribute -> heading of the arrow in the panel plane, degrees from "up", or u-turn
    TEAttribute.GO_STRAIGHT: 0.0, TEAttribute.TURN_LEFT: 90.0, TEAttribute.TURN_RIGHT: -90.0,
    TEAttribute.SLIGHT_LEFT: 45.0, TEAttribute.SLIGHT_RIGHT: -45.0, TEAttribute.U_TURN: 180.0,
    TEAttribute.NO_LEFT_TURN: 90.0, TEAttribute.NO_RIGHT_TURN: -90.0, TEAttribute.NO_U_TURN: 180.0,
}
PROHIBITING = {TEAttribute.NO_LEFT_TURN, TEAttribute.NO_RIGHT_TURN, TEAttribute.NO_U_TURN}


def _arrow_2d(angle_deg: float, size: float) -> list[np.ndarray]:
    """Triangles (k, 3, 2) of an arrow pointing ``angle_deg`` from up, in panel units (right, up)."""
    s = size
    shaft = np.array([[-0.07, -0.35], [0.07, -0.35], [0.07, 0.1], [-0.07, 0.1]]) * s
    head = np.array([[-0.22, 0.1], [0.22, 0.1], [0.0, 0.38]]) * s
    tris = [shaft[[0, 1, 2]], shaft[[0, 2, 3]], head]
    a = math.radians(angle_deg)
    R = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return [t @ R.T for t in tris]


def sign_parts(te: TrafficElement, ground_z) -> tuple[list, list, list, list]:
    """(panel face, panel back, arrow/prohibition symbol, pole) meshes of one road sign."""
    right, up = panel_frame(te)
    face = oriented_box(te.center - te.normal * (SIGN_DEPTH / 2), right, (te.width, SIGN_DEPTH, te.height))
    symbol = []
    angle = ARROWS.get(te.attribute)
    if angle is not None:
        lift = te.normal * MARKING_LIFT
        for tri in _arrow_2d(angle, min(te.width, te.height)):
            symbol.append((te.center + lift + tri[:, :1] * right + tri[:, 1:] * up, np.array([[0, 1, 2]])))
    prohibit = []
    if te.attribute in PROHIBITING:
        d = 0.38 * min(te.width, te.height)
        a = te.center + te.normal * (2 * MARKING_LIFT) - right * d + up * d
        b = te.center + te.normal * (2 * MARKING_LIFT) + right * d - up * d
        line = np.stack([a, b])
        n = np.cross(te.normal, b - a)
        n /= np.linalg.norm(n)
        w = 0.06 * min(te.width, te.height)
        prohibit.append(strip(line + n * w, line - n * w))
    back = te.center - te.normal * (SIGN_DEPTH + 0.05)
    pole = box_between(np.array([back[0], back[1], ground_z(back) - 0.1]), back + up * (te.height / 2 - 0.05),
                        size=0.08)
    return [face], symbol, prohibit, [pole]



def lamp_vertices(lights: tuple[TrafficElement, ...], tls_states: dict[str, str]) -> dict[str, np.ndarray]:
    """Vertices of the three lit-lamp meshes for the frame's TLS states."""
    out = {}
    colours = [light_attribute(te, tls_states.get(te.tls_id, "")) for te in lights]
    for slot, colour in enumerate(LAMP_ORDER):
        quads = [lamp_quad(te, slot, LAMP_LIFT if lit == colour else -LAMP_HIDE)[0]
                 for te, lit in zip(lights, colours)]
        out[f"lamp_{colour.name.lower()}"] = np.concatenate(quads)
    return out

