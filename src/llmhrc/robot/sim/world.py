"""The MuJoCo model and data of one kitchen scene, with name lookups and the door mechanisms."""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from llmhrc.core.catalog import APPLIANCES
from llmhrc.robot.sim import hsr_model, kitchen

PUSH_UNLATCH = 0.026  # the cabinet unlatches once pushed in ~1.5 degrees
POP_OPEN = 0.30  # … and springs open this far
LATCH_CHECK_STEPS = 5


@dataclass
class _Latch:
    joint: int
    qadr: int
    latched: bool = True
    popped: bool = False


class World:
    """Compiled model + data for a ``SceneSpec``; advances physics and runs the latch."""

    def __init__(self, spec: kitchen.SceneSpec) -> None:
        self.spec = spec
        self.model = mujoco.MjModel.from_xml_string(kitchen.build_mjcf(spec))
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = {n: int(m.jnt_qposadr[m.joint(n).id]) for n in hsr_model.JOINTS}
        self.dadr = {n: int(m.jnt_dofadr[m.joint(n).id]) for n in hsr_model.JOINTS}
        self.act = {n: int(m.actuator(n).id) for n in [*hsr_model.JOINTS, "gripper"]}
        self.ik_qadr = np.array([self.qadr[n] for n in hsr_model.IK_JOINTS])
        self.ik_act = np.array([self.act[n] for n in hsr_model.IK_JOINTS])
        self.finger_geoms = {m.geom("hand_l_finger").id, m.geom("hand_r_finger").id}
        self.robot_body = m.body("base_link").id
        self.robot_bodies = {b for b in range(m.nbody) if self._root_of(b) == self.robot_body}
        self.latches: dict[str, _Latch] = {}
        for a in spec.appliances:
            if APPLIANCES[a].push_latch:
                j = m.joint(f"{a}_door").id
                self.latches[a] = _Latch(j, int(m.jnt_qposadr[j]))
        self.instance_of_geom = self._instances()
        self._init_state()

    def _instances(self) -> dict[int, tuple[str, str]]:
        """Geom id → (instance name, class) for every geom that shows a detectable thing."""
        m = self.model
        out: dict[int, tuple[str, str]] = {}
        appliances = set(self.spec.appliances)
        for g in range(m.ngeom):
            body = m.body(int(m.geom_bodyid[g])).name
            gname = m.geom(g).name
            if body in self.spec.objects:
                out[g] = (body, self.spec.objects[body].cls)
            elif body.endswith("_knob") and body[: -len("_knob")] in appliances:
                out[g] = (body, body)
            elif gname.startswith(tuple(f"{a}_handle" for a in appliances)):
                part = gname[: gname.index("_handle") + len("_handle")]
                out[g] = (part, part)
            else:
                a = body[: -len("_door")] if body.endswith("_door") else body
                if a in appliances:
                    out[g] = (a, a)
        return out

    def _root_of(self, b: int) -> int:
        m = self.model
        while m.body_parentid[b] != 0:
            b = int(m.body_parentid[b])
        return b

    def _init_state(self) -> None:
        m, d = self.model, self.data
        # the base body spawns at the origin, so its joint values are its world pose
        home = dict(hsr_model.HOME)
        home.update(zip(("base_x", "base_y", "base_yaw"), self.spec.base))
        for n, v in home.items():
            d.qpos[self.qadr[n]] = v
        d.qpos[self.qadr["torso_lift"]] = 0.5 * home["arm_lift"]
        d.qpos[self.qadr["head_tilt"]] = -0.45
        d.qpos[m.jnt_qposadr[m.joint("hand_l_finger").id]] = hsr_model.FINGER_MAX
        d.qpos[m.jnt_qposadr[m.joint("hand_r_finger").id]] = hsr_model.FINGER_MAX
        for a, ang in self.spec.door_angles.items():
            d.qpos[m.jnt_qposadr[m.joint(f"{a}_door").id]] = ang
        for n in hsr_model.JOINTS:
            d.ctrl[self.act[n]] = d.qpos[self.qadr[n]]
        d.ctrl[self.act["gripper"]] = hsr_model.FINGER_MAX
        mujoco.mj_forward(m, d)

    # ------------------------------------------------------------------ physics

    def step(self, n: int = 1) -> None:
        """Advance ``n`` physics steps; the latch is checked at least every 10 ms."""
        if not self.latches:
            mujoco.mj_step(self.model, self.data, nstep=n)
            return
        while n > 0:
            k = min(n, LATCH_CHECK_STEPS)
            mujoco.mj_step(self.model, self.data, nstep=k)
            self._update_latches()
            n -= k

    def _update_latches(self) -> None:
        m, d = self.model, self.data
        for lt in self.latches.values():
            q = d.qpos[lt.qadr]
            if lt.latched and q < -PUSH_UNLATCH:
                lt.latched = False
                m.jnt_range[lt.joint, 1] = APPLIANCES["cabinet"].open_limit
                m.jnt_stiffness[lt.joint] = 2.0
                m.qpos_spring[lt.qadr] = POP_OPEN
            elif not lt.latched and not lt.popped and q > POP_OPEN - 0.05:
                lt.popped = True
                m.jnt_stiffness[lt.joint] = 0.0
            elif not lt.latched and lt.popped and q < 0.01:
                lt.latched, lt.popped = True, False
                m.jnt_range[lt.joint, 1] = 0.005
                m.jnt_stiffness[lt.joint] = 30.0
                m.qpos_spring[lt.qadr] = 0.0

    # ------------------------------------------------------------------ reading state

    def joint(self, name: str) -> float:
        return float(self.data.qpos[self.model.jnt_qposadr[self.model.joint(name).id]])

    def body_pos(self, name: str) -> np.ndarray:
        return self.data.body(name).xpos.copy()

    def body_mat(self, name: str) -> np.ndarray:
        return self.data.body(name).xmat.reshape(3, 3).copy()

    def site_pos(self, name: str) -> np.ndarray:
        return self.data.site(name).xpos.copy()

    def base_pose(self) -> tuple[float, float, float]:
        """World (x, y, yaw) of the base."""
        return tuple(float(self.data.qpos[self.qadr[n]]) for n in ("base_x", "base_y", "base_yaw"))  # type: ignore[return-value]

    def finger_contacts(self) -> dict[int, set[int]]:
        """Body ids touched by each finger geom."""
        m, d = self.model, self.data
        out: dict[int, set[int]] = {g: set() for g in self.finger_geoms}
        for i in range(d.ncon):
            c = d.contact[i]
            for g, other in ((c.geom1, c.geom2), (c.geom2, c.geom1)):
                if g in out and int(m.geom_bodyid[other]) not in self.robot_bodies:
                    out[g].add(int(m.geom_bodyid[other]))
        return out

    def robot_contacts(self, ignore_bodies: set[int] = frozenset()) -> list[str]:
        """Names of non-robot bodies touching the robot anywhere but the fingers."""
        m, d = self.model, self.data
        hits: set[str] = set()
        for i in range(d.ncon):
            c = d.contact[i]
            b1, b2 = int(m.geom_bodyid[c.geom1]), int(m.geom_bodyid[c.geom2])
            for g, b, ob in ((c.geom1, b1, b2), (c.geom2, b2, b1)):
                touching_robot = b in self.robot_bodies and g not in self.finger_geoms
                if touching_robot and ob not in self.robot_bodies and ob not in ignore_bodies and ob != 0:
                    hits.add(m.body(ob).name)
        return sorted(hits)
