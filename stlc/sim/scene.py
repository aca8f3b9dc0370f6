"""The simulation scene: Agility Robotics' Cassie (menagerie ``cassie.xml``) on a floor, built with
``mujoco.MjSpec``.

Why in code and not menagerie's ``scene.xml``: that file sets gravity to zero, and the robot's geoms
default to ``condim 1`` (frictionless) with contype/conaffinity bits that an unconfigured floor never
matches (brief section 8).  The floor here has ``conaffinity 15`` (it collides with every robot
collision class: 1, 2 and 4) and ``condim 3`` (pyramidal friction, mu = 1), and gravity is
(0, 0, -9.81).  The model's springs (knee-shin 1500 N m/rad, heel 1250 N m/rad) and its four closed
chains (achilles and plantar rods, MuJoCo ``connect`` equalities) are left exactly as they are: this
is the high-fidelity plant that the whole-body controller must cope with.

The treadmill is a marked rectangle on the floor (visual only, no collisions); its bounds are the
``phi_foot`` region of the locomotion spec and are exported as :data:`TREADMILL`.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

__all__ = ["TREADMILL", "Treadmill", "ModelUnavailable", "load_cassie_spec", "build_scene", "build_model"]


@dataclass(frozen=True)
class Treadmill:
    """Axis-aligned treadmill surface in world coordinates [m]: footholds must stay inside."""

    x_min: float = -2.0
    x_max: float = 30.0
    y_min: float = -0.6
    y_max: float = 0.6

    def contains(self, x: float, y: float) -> bool:
        return self.x_min <= x <= self.x_max and self.y_min <= y <= self.y_max


TREADMILL = Treadmill()


class ModelUnavailable(RuntimeError):
    """The Cassie model could not be loaded (no internet and no ``MENAGERIE_ROOT``)."""


def _default_menagerie_root() -> None:
    """Point ``mujoco_menagerie`` at ``../shared/menagerie`` when the user has not chosen a root.

    This only sets ``MENAGERIE_ROOT`` when it is unset and the sibling folder exists; it never copies
    anything into the repository.
    """
    if os.environ.get("MENAGERIE_ROOT"):
        return
    here = os.path.dirname(os.path.abspath(__file__))
    cand = os.path.normpath(os.path.join(here, "..", "..", "..", "shared", "menagerie"))
    if os.path.isdir(os.path.join(cand, "agility_cassie")):
        os.environ["MENAGERIE_ROOT"] = cand


def load_cassie_spec():
    """Return menagerie's Cassie as a fresh ``mujoco.MjSpec`` or raise :class:`ModelUnavailable`."""
    _default_menagerie_root()
    try:
        import mujoco_menagerie

        return mujoco_menagerie.get("agility_cassie").spec("cassie")
    except Exception as exc:  # download failure, missing root, ... : one clear error for callers
        raise ModelUnavailable(
            "Cassie model unavailable: set MENAGERIE_ROOT to a MuJoCo Menagerie root holding "
            f"agility_cassie/ (e.g. ../shared/menagerie); the loader said: {exc}"
        ) from exc


def build_scene(treadmill: Treadmill = TREADMILL):
    """Cassie on a floor with gravity and a marked treadmill; returns the ``mujoco.MjSpec``."""
    import mujoco

    spec = load_cassie_spec()
    spec.option.gravity = [0.0, 0.0, -9.81]
    spec.option.timestep = 0.0005  # the 2 kHz control period; one controller tick per physics step
    # Dense constraint Jacobians: the controller reads the loop-closure rows from efc_J.
    spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    # Nothing in stlc.sim reads the sensors (the controllers read MjData's state): skip computing them.
    # They feed nothing back, so the dynamics are bit-identical (tests/sim: test_sensors_off_changes_no_state),
    # and the IMU's accelerometer no longer makes every step run MuJoCo's post-constraint RNE (~10 % of
    # a walking step, ~6 us).  ``model.opt.disableflags`` clears it for a caller who wants sensordata.
    spec.option.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    spec.visual.global_.offwidth = 1280
    spec.visual.global_.offheight = 720

    tex = spec.add_texture(name="grid", type=mujoco.mjtTexture.mjTEXTURE_2D,
                           builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER,
                           rgb1=[0.2, 0.3, 0.4], rgb2=[0.1, 0.2, 0.3], width=300, height=300)
    # no reflectance: the mirror image of the robot was drawn in the floor *outside* the treadmill box
    mat = spec.add_material(name="grid", texrepeat=[5, 5], reflectance=0.0)
    mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = tex.name
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.3, 0.5, 0.7], rgb2=[0.0, 0.0, 0.0], width=512, height=512)

    world = spec.worldbody
    # The sun casts no shadow: a directional light's shadow map is an orthographic box sized by the
    # model's extent (~32 m here, the treadmill's length), and the floor beyond it, towards the
    # horizon, sampled the map's border and rendered as dark blocks. The robot's shadow comes from
    # menagerie's spotlight, which tracks the pelvis. (tests/sim: test_render_horizon_has_no_dark_blocks)
    world.add_light(name="sun", pos=[0, 0, 5], dir=[0, 0, -1], type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                    castshadow=False)
    world.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 0.05],
                   material="grid", contype=0, conaffinity=15, condim=3, friction=[1.0, 0.005, 0.0001])
    cx = 0.5 * (treadmill.x_min + treadmill.x_max)
    cy = 0.5 * (treadmill.y_min + treadmill.y_max)
    world.add_geom(name="treadmill", type=mujoco.mjtGeom.mjGEOM_BOX,
                   pos=[cx, cy, 0.0005],
                   size=[0.5 * (treadmill.x_max - treadmill.x_min), 0.5 * (treadmill.y_max - treadmill.y_min), 0.0005],
                   rgba=[0.15, 0.15, 0.15, 0.6], contype=0, conaffinity=0, group=0)
    return spec


def build_model(treadmill: Treadmill = TREADMILL):
    """Compile :func:`build_scene` into a ``mujoco.MjModel``."""
    return build_scene(treadmill).compile()
