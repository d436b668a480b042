"""URDF text of the three finger configurations on one RG6-like body, generated from their sizes.

Frame: the palm's bottom face centre is the tool frame; jaws close along x; fingers hang along -z.
Jaw joints are prismatic, 0 = fully open, positive = closing. Soft fingers are chains of
`SEGMENTS` links on passive revolute joints (positive = bending outwards, away from the object),
hung from an axial prismatic joint (positive = pushed up along the finger, up to AXIAL_TRAVEL_M).
Link inertias of the soft segments are raised ~150x above their true values: the explicit joint
springs diverge with the real ones (an explicit spring of stiffness k on a link of inertia I stays
stable only while k dt^2 / I is small).
"""

from __future__ import annotations

from dataclasses import dataclass

from adapters.core.profiles import GripperProfile

SEGMENTS = 3
# How far a soft finger can give along its length before it is solid (the buckled finger folded).
AXIAL_TRAVEL_M = 0.04


@dataclass(frozen=True)
class Geometry:
    finger_len: float          # palm to fingertip
    thickness: float           # along the closing direction
    finger_width: float        # across it, one finger
    finger_offsets: tuple[float, ...]   # y of each finger on a side
    soft: bool
    stub: float = 0.02         # rigid root of a soft finger (the RG6 finger it is mounted on)


def geometry(profile: GripperProfile) -> Geometry:
    if not profile.soft:
        return Geometry(0.10, 0.012, profile.finger_width_m, (0.0,), soft=False)
    if profile.fingers == 2:
        return Geometry(0.11, 0.014, profile.finger_width_m, (0.0,), soft=True)
    return Geometry(0.11, 0.014, 0.025, (-0.02, 0.02), soft=True)


def _box(size, xyz, rgba) -> str:
    s = " ".join(f"{v:.5f}" for v in size)
    o = " ".join(f"{v:.5f}" for v in xyz)
    return (f'<visual><origin xyz="{o}"/><geometry><box size="{s}"/></geometry>'
            f'<material name="{rgba.replace(" ", "_").replace(".", "")}"><color rgba="{rgba}"/></material></visual>'
            f'<collision><origin xyz="{o}"/><geometry><box size="{s}"/></geometry></collision>')


def _inertial(mass: float, diag: float, xyz=(0, 0, 0)) -> str:
    o = " ".join(f"{v:.5f}" for v in xyz)
    return (f'<inertial><origin xyz="{o}"/><mass value="{mass}"/>'
            f'<inertia ixx="{diag}" iyy="{diag}" izz="{diag}" ixy="0" ixz="0" iyz="0"/></inertial>')


def urdf(profile: GripperProfile) -> str:
    g = geometry(profile)
    stroke = profile.stroke_m
    travel = (stroke - profile.min_width_m) / 2
    grey, dark, soft = "0.75 0.75 0.78 1", "0.25 0.25 0.28 1", "0.15 0.55 0.95 1"
    links = [f'<link name="palm">{_inertial(0.8, 0.002)}'
             f'{_box((stroke + 0.05, 0.06, 0.05), (0, 0, 0.025), grey)}</link>']
    joints = []
    span = max(g.finger_offsets) - min(g.finger_offsets) + g.finger_width
    for side, sign in (("l", -1), ("r", 1)):
        jaw_x = sign * (stroke / 2 + g.thickness / 2)
        axis = f"{-sign} 0 0"
        rigid_len = g.finger_len if not g.soft else g.stub
        links.append(f'<link name="jaw_{side}">{_inertial(0.1, 1e-4, (0, 0, -rigid_len / 2))}'
                     f'{_box((g.thickness, span, rigid_len), (0, 0, -rigid_len / 2), dark)}</link>')
        joints.append(f'<joint name="jaw_{side}" type="prismatic"><parent link="palm"/><child link="jaw_{side}"/>'
                      f'<origin xyz="{jaw_x:.5f} 0 0"/><axis xyz="{axis}"/>'
                      f'<limit lower="0" upper="{travel:.5f}" effort="200" velocity="0.3"/></joint>')
        if not g.soft:
            continue
        seg = (g.finger_len - g.stub) / SEGMENTS
        bend_axis = f"0 {-sign} 0"   # positive angle swings the tip outwards on both sides
        for f, y in enumerate(g.finger_offsets):
            # the axial joint: the finger gives along its length (it buckles) under a load on its tip
            axial = f"ax_{side}{f}"
            links.append(f'<link name="{axial}">{_inertial(0.01, 1e-4)}</link>')
            joints.append(f'<joint name="{axial}" type="prismatic"><parent link="jaw_{side}"/><child link="{axial}"/>'
                          f'<origin xyz="0 {y:.5f} {-g.stub:.5f}"/><axis xyz="0 0 1"/>'
                          f'<limit lower="0" upper="{AXIAL_TRAVEL_M:.5f}" effort="200" velocity="1"/></joint>')
            parent = axial
            for k in range(SEGMENTS):
                name = f"f{side}{f}_{k}"
                links.append(f'<link name="{name}">{_inertial(0.015, 2e-4, (0, 0, -seg / 2))}'
                             f'{_box((g.thickness, g.finger_width, seg), (0, 0, -seg / 2), soft)}</link>')
                origin = "0 0 0" if k == 0 else f"0 0 {-seg:.5f}"
                joints.append(f'<joint name="{name}" type="revolute"><parent link="{parent}"/><child link="{name}"/>'
                              f'<origin xyz="{origin}"/><axis xyz="{bend_axis}"/>'
                              f'<limit lower="-0.6" upper="1.2" effort="5" velocity="10"/></joint>')
                parent = name
    text = f'<?xml version="1.0"?><robot name="{profile.name}">{"".join(links)}{"".join(joints)}</robot>'
    # One element per line: pybullet's URDF reader failed to parse the omni4 text on one ~11 kB line
    # (XML_ERROR_PARSING_ATTRIBUTE, depending on what it had read before) and reads it split into lines.
    return text.replace("><", ">\n<") + "\n"
