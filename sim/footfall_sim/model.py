"""MuJoCo models of the robots Footfall knows, built from their URDFs with MjSpec.

Two robots (:data:`ROBOTS`): Footfall's HRP-2 (``config/robots/hrp2.urdf``) and Talos
(``config/robots/talos_reduced.urdf``, example-robot-data's). The URDFs have no floating base and
no sole collision, so the generator adds what a simulation needs:

* ``fusestatic`` off (the fixed sole frames stay bodies) and a free joint on the root link;
* one collision box per sole with its bottom face on the sole frame (HRP-2: the URDF's foot
  visual, 0.2172 x 0.138 m, 0.01 m ahead of the ankle, checked in :func:`foot_box_from_urdf`;
  Talos: the 0.21 x 0.13 m foot box of example-robot-data's ``talos_reduced_box.urdf``, centred
  under the ankle), massless, in the sole body so that the sole's force/torque sensor sees the
  contact wrench only;
* the visual solids (HRP-2's boxes and cylinders, Talos's meshes from the installed
  example-robot-data) kept as geoms that touch the floor only (so a fall lands), never each other;
* a floor plane, joint armature, one torque actuator per joint limited to the URDF's ``effort``;
* a site at each sole frame with a force and a torque sensor (``l_sole_force``/``l_sole_torque``,
  ``r_sole_...``: the soles go by HRP-2's names whatever the robot), expressed in the sole frame;
* options: 1 ms step, ``implicitfast``, contact time constant 5 ms, floor/sole friction.

Robustness options: ``friction`` and ``com_offset`` (added to the trunk body's centre of mass, in
its frame: a model error the references do not know about).
"""

from __future__ import annotations

import os
import re
import sysconfig
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import mujoco
import numpy as np

#: The soles by their logical names (HRP-2's frame names), left first.
SOLES = ("l_sole", "r_sole")

# Collision bits: the floor (1) touches the soles (1) and the visual solids (2); solids touch nothing
# else, the soles touch each other.
_FLOOR = dict(contype=1, conaffinity=2 | 1)
_SOLE = dict(contype=1, conaffinity=1)
_SOLID = dict(contype=2, conaffinity=0)


@dataclass(frozen=True)
class RobotSpec:
    """What the generator and the low-level controller need to know of one robot's URDF."""

    name: str
    urdf: str  # file name in config/robots/
    root: str  # the root link: the free joint goes on it
    torso: str  # the trunk body ``com_offset`` moves
    sole_link: dict[str, str]  # logical sole -> the URDF's sole frame link
    sole_parent: dict[str, str]  # logical sole -> the foot link that carries it
    leg_prefix: dict[str, str]  # logical sole -> the name prefix of that leg's joints
    com_height: float  # m, the walking configuration's (config/*.toml [robot] com_height)
    foot_box: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None  # size, centre
    # in the sole frame; None: the URDF's visual box of the foot link

    def is_leg(self, joint: str) -> bool:
        return joint.startswith(tuple(self.leg_prefix.values()))


ROBOTS = {
    "hrp2": RobotSpec(
        name="hrp2", urdf="hrp2.urdf", root="WAIST", torso="CHEST_LINK1",  # 23.5 of 57.7 kg
        sole_link={"l_sole": "l_sole", "r_sole": "r_sole"},
        sole_parent={"l_sole": "LLEG_LINK5", "r_sole": "RLEG_LINK5"},
        leg_prefix={"l_sole": "LLEG", "r_sole": "RLEG"}, com_height=0.814,
    ),
    "talos": RobotSpec(
        name="talos", urdf="talos_reduced.urdf", root="base_link", torso="torso_2_link",
        sole_link={"l_sole": "left_sole_link", "r_sole": "right_sole_link"},
        sole_parent={"l_sole": "leg_left_6_link", "r_sole": "leg_right_6_link"},
        leg_prefix={"l_sole": "leg_left_", "r_sole": "leg_right_"}, com_height=0.87,
        foot_box=((0.21, 0.13, 0.02), (0.0, 0.0, 0.01)),
    ),
}


def robot_spec(name: str) -> RobotSpec:
    try:
        return ROBOTS[name]
    except KeyError:
        raise ValueError(f"unknown robot {name!r} (known: {', '.join(ROBOTS)})") from None


def robot_of_joints(names) -> str:
    """The robot whose legs these joint names are (``joints.csv``'s columns, a ``joints`` message)."""
    names = list(names)
    for spec in ROBOTS.values():
        if any(spec.is_leg(n) for n in names):
            return spec.name
    raise ValueError(f"no known robot has the joints {names[:4]}...")


def repo_root() -> Path:
    """The Footfall checkout: ``FOOTFALL_ROOT``, else the parent of ``sim/``."""
    env = os.environ.get("FOOTFALL_ROOT")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[2]


def default_urdf(robot: str = "hrp2") -> Path:
    return repo_root() / "config" / "robots" / robot_spec(robot).urdf


def example_robot_data() -> Path:
    """example-robot-data's share directory in this Python's environment (Talos's meshes)."""
    return Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix" / "share" / "example-robot-data"


@dataclass(frozen=True)
class ModelOptions:
    """What the generator can change. Defaults: the checked walking set-up."""

    robot: str = "hrp2"  # a key of ROBOTS
    urdf: Path | None = None  # None: config/robots/ of the robot
    timestep: float = 0.001  # s
    friction: float = 1.0  # Coulomb coefficient, floor and soles
    contact_timeconst: float = 0.005  # s, MuJoCo solref[0]
    contact_dampratio: float = 1.0
    armature: float = 0.1  # kg m^2 per joint
    joint_damping: float = 0.0  # N m s/rad
    com_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)  # m, the trunk's CoM shift (HRP-2: CHEST_LINK1)
    sole_margin: float = 0.0  # m added to each side of the sole box (0 = the URDF's foot)
    floor_size: float = 50.0  # m half-size (the plane is infinite for contacts)

    def validate(self) -> None:
        robot_spec(self.robot)
        if not (0 < self.timestep <= 0.01):
            raise ValueError(f"timestep {self.timestep} s: expected 0 < dt <= 0.01")
        if not (0 < self.friction <= 5):
            raise ValueError(f"friction {self.friction}: expected 0 < mu <= 5")
        if not (self.contact_timeconst >= 2 * self.timestep):
            raise ValueError("contact_timeconst must be at least two timesteps")
        if self.armature < 0 or self.joint_damping < 0:
            raise ValueError("armature and joint_damping must be >= 0")
        if len(self.com_offset) != 3 or not all(np.isfinite(self.com_offset)):
            raise ValueError("com_offset must be three finite numbers")
        if max(abs(c) for c in self.com_offset) > 0.2:
            raise ValueError("com_offset beyond 0.2 m")


@dataclass
class FootBox:
    size: np.ndarray  # full sizes (m)
    center: np.ndarray  # in the sole frame (m)


def _urdf_tree(urdf: Path) -> ET.Element:
    return ET.parse(urdf).getroot()


def foot_box(robot: str = "hrp2", urdf: Path | None = None, sole: str = "l_sole") -> FootBox:
    """The sole collision box of ``robot`` in the sole frame."""
    spec = robot_spec(robot)
    if spec.foot_box is not None:
        size, center = spec.foot_box
        return FootBox(size=np.array(size), center=np.array(center))
    return foot_box_from_urdf(urdf or default_urdf(robot), sole, spec)


def foot_box_from_urdf(urdf: Path, sole: str = "l_sole", spec: RobotSpec | None = None) -> FootBox:
    """The foot solid of the URDF in the sole frame (the visual box of the sole's parent link)."""
    spec = spec or ROBOTS["hrp2"]
    root = _urdf_tree(urdf)
    parent, sole = spec.sole_parent[sole], spec.sole_link[sole]
    link = next(l for l in root.iter("link") if l.get("name") == parent)
    vis = link.find("visual")
    box = vis.find("geometry/box")
    size = np.array([float(v) for v in box.get("size").split()])
    vo = np.array([float(v) for v in vis.find("origin").get("xyz").split()])
    joint = next(j for j in root.iter("joint") if j.find("child").get("link") == sole)
    so = np.array([float(v) for v in joint.find("origin").get("xyz").split()])
    return FootBox(size=size, center=vo - so)


def urdf_effort_limits(urdf: Path) -> dict[str, float]:
    """``effort`` of every revolute/prismatic joint of the URDF, by name (the oracle for tests)."""
    out = {}
    for j in _urdf_tree(urdf).iter("joint"):
        if j.get("type") in ("revolute", "prismatic", "continuous"):
            lim = j.find("limit")
            out[j.get("name")] = float(lim.get("effort")) if lim is not None else float("inf")
    return out


def _urdf_with_compiler(urdf: Path) -> str:
    """URDF text with a ``<mujoco><compiler .../></mujoco>`` block (keeps visuals and frames);
    ``package://example-robot-data/`` meshes point into the installed package."""
    text = urdf.read_text()
    strip = "true"
    if "package://example-robot-data/" in text:
        share = example_robot_data()
        if not share.is_dir():
            raise FileNotFoundError(f"{urdf}'s meshes: example-robot-data is not installed ({share} missing)")
        text = text.replace("package://example-robot-data/", f"{share}/")
        strip = "false"
    block = (
        '<mujoco><compiler fusestatic="false" discardvisual="false" balanceinertia="false" '
        f'strippath="{strip}" angle="radian"/></mujoco>'
    )
    return re.sub(r"(<robot[^>]*>)", r"\1" + block, text, count=1)


def build_spec(opts: ModelOptions | None = None) -> mujoco.MjSpec:
    """The MjSpec of the simulated robot (see the module doc)."""
    opts = opts or ModelOptions()
    opts.validate()
    rs = robot_spec(opts.robot)
    urdf = Path(opts.urdf) if opts.urdf else default_urdf(opts.robot)
    spec = mujoco.MjSpec.from_string(_urdf_with_compiler(urdf))
    spec.modelname = f"footfall_{rs.name}"

    # Options.
    spec.option.timestep = opts.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_PYRAMIDAL
    spec.option.gravity = [0.0, 0.0, -9.81]

    # Visual solids: floor contacts only, no mass (inertials come from the URDF).
    for g in spec.geoms:
        g.contype, g.conaffinity = _SOLID["contype"], _SOLID["conaffinity"]
        g.group = 1
        g.density = 0.0
        g.rgba = [0.7, 0.7, 0.75, 1.0]

    # The foot links' visuals coincide with the sole boxes: they must not carry load.
    for link in rs.sole_parent.values():
        for g in spec.body(link).geoms:
            g.contype, g.conaffinity = 0, 0

    # Free root.
    waist = spec.body(rs.root)
    if waist is None:
        raise ValueError(f"{urdf}: no root link {rs.root}")
    waist.add_freejoint(name="root")

    # Joints: armature, damping; actuators with the URDF effort limits.
    efforts = urdf_effort_limits(urdf)
    for j in spec.joints:
        if j.type == mujoco.mjtJoint.mjJNT_FREE:
            continue
        j.armature = opts.armature
        j.damping = [opts.joint_damping, 0.0, 0.0]
        eff = efforts[j.name]
        a = spec.add_actuator(name=j.name, target=j.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        a.gainprm[0] = 1.0
        a.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.ctrlrange = [-eff, eff]
        a.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        a.forcerange = [-eff, eff]

    # Soles: collision box, site, F/T sensors.
    solref = [opts.contact_timeconst, opts.contact_dampratio]
    fric = [opts.friction, 0.005, 0.0001]
    for sole in SOLES:
        body = spec.body(rs.sole_link[sole])
        if body is None:
            raise ValueError(f"{urdf}: no sole frame {rs.sole_link[sole]}")
        fb = foot_box(opts.robot, urdf, sole)
        half = fb.size / 2 + np.array([opts.sole_margin, opts.sole_margin, 0.0])
        body.add_geom(
            name=f"{sole}_box",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=half.tolist(),
            pos=fb.center.tolist(),
            density=0.0,
            friction=fric,
            solref=solref,
            condim=6,
            rgba=[0.2, 0.4, 0.8, 1.0],
            group=0,
            contype=_SOLE["contype"],
            conaffinity=_SOLE["conaffinity"],
        )
        body.add_site(name=f"{sole}_site", pos=[0, 0, 0], size=[0.01, 0.01, 0.01])
        spec.add_sensor(
            name=f"{sole}_force", type=mujoco.mjtSensor.mjSENS_FORCE,
            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{sole}_site",
        )
        spec.add_sensor(
            name=f"{sole}_torque", type=mujoco.mjtSensor.mjSENS_TORQUE,
            objtype=mujoco.mjtObj.mjOBJ_SITE, objname=f"{sole}_site",
        )

    # Trunk CoM offset (a model error unknown to the references).
    if any(opts.com_offset):
        torso = spec.body(rs.torso)
        torso.ipos = (np.asarray(torso.ipos) + np.asarray(opts.com_offset)).tolist()

    # Floor, light, a tracking camera.
    world = spec.worldbody
    tex = spec.add_texture(
        name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D, builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
        rgb1=[0.25, 0.3, 0.35], rgb2=[0.35, 0.4, 0.45], width=256, height=256,
    )
    mat = spec.add_material(name="grid", texrepeat=[8, 8], reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "grid"
    del tex
    world.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[opts.floor_size, opts.floor_size, 0.1],
        friction=fric, solref=solref, condim=6, material="grid",
        contype=_FLOOR["contype"], conaffinity=_FLOOR["conaffinity"],
    )
    world.add_light(name="sun", pos=[0, 0, 4], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    castshadow=0)
    waist.add_camera(
        name="track", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM, pos=[0.6, -3.0, 0.6],
        xyaxes=[1, 0.2, 0, 0, 0, 1],
    )
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 960
    return spec


@dataclass
class Robot:
    """A compiled model and the index maps the controller and the player use."""

    model: mujoco.MjModel
    spec: RobotSpec
    joint_names: list[str]  # actuated joints, in actuator order
    qadr: np.ndarray  # qpos address of each actuated joint
    vadr: np.ndarray  # dof address of each actuated joint
    effort: np.ndarray  # actuator limits (N m)
    sole_body: dict[str, int] = field(default_factory=dict)
    sole_site: dict[str, int] = field(default_factory=dict)
    sole_geom: dict[str, int] = field(default_factory=dict)
    sensor_adr: dict[str, int] = field(default_factory=dict)
    floor_geom: int = -1
    root_body: int = -1
    torso_body: int = -1
    total_mass: float = 0.0

    @property
    def nu(self) -> int:
        return len(self.joint_names)

    @cached_property
    def sole_sensors(self) -> tuple[tuple[str, int, int, int], ...]:
        """(sole, force sensor address, torque sensor address, site) of each sole."""
        adr = self.sensor_adr
        return tuple((s, adr[f"{s}_force"], adr[f"{s}_torque"], self.sole_site[s]) for s in SOLES)


def build(opts: ModelOptions | None = None) -> Robot:
    """Compile the model and collect its index maps."""
    spec = build_spec(opts)
    m = spec.compile()
    names = [mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, i) for i in range(m.nu)]
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in names]
    opts = opts or ModelOptions()
    rs = robot_spec(opts.robot)
    r = Robot(
        model=m,
        spec=rs,
        joint_names=names,
        qadr=np.array([m.jnt_qposadr[j] for j in jid]),
        vadr=np.array([m.jnt_dofadr[j] for j in jid]),
        effort=m.actuator_ctrlrange[:, 1].copy(),
    )
    for s in SOLES:
        r.sole_body[s] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, rs.sole_link[s])
        r.sole_site[s] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{s}_site")
        r.sole_geom[s] = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, f"{s}_box")
        for kind in ("force", "torque"):
            sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SENSOR, f"{s}_{kind}")
            r.sensor_adr[f"{s}_{kind}"] = int(m.sensor_adr[sid])
    r.floor_geom = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    r.root_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, rs.root)
    r.torso_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, rs.torso)
    r.total_mass = float(m.body_subtreemass[0])
    return r


def to_mjcf(opts: ModelOptions | None = None) -> str:
    """The generated model as MJCF text (``footfall-sim model --out FILE``)."""
    spec = build_spec(opts)
    spec.compile()
    return spec.to_xml()
