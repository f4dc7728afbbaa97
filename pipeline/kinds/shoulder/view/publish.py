"""Foxglove messages of a trial's view, logged on ``foxglove-sdk`` channels of one context.

The same ``ViewChannels`` serve the MCAP file (``exocompat view``) and the live WebSocket
server (``replay --foxglove``, ``record --foxglove``): a sink is the context's business.
Message builders take arrays and return SDK message objects; nothing here reads a file.
"""

from __future__ import annotations

import numpy as np

from pipeline.kinds.shoulder.view import channels as ch
from pipeline.robot.fk import frame_poses
from pipeline.robot.model import DeviceModel
from pipeline.robot.urdf import JOINT_RADIUS_M, link_transforms


def sdk():
    """The ``foxglove`` package (extra ``viewer``), or a clear error naming the extra."""
    from pipeline.acquisition.device import import_driver

    return import_driver("foxglove", "foxglove", "viewer", "foxglove-sdk")


def _stamp(fm, t_ns: int):
    return fm.Timestamp(sec=t_ns // 1_000_000_000, nsec=t_ns % 1_000_000_000)


def _transform(fm, t_ns: int, parent: str, child: str, p, q_xyzw):
    return fm.FrameTransform(
        timestamp=_stamp(fm, t_ns),
        parent_frame_id=parent,
        child_frame_id=child,
        translation=fm.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
        rotation=fm.Quaternion(
            x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]), w=float(q_xyzw[3])
        ),
    )


def batch_xyzw(matrices: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions (x, y, z, w) of (n, 4, 4) poses, in one vectorised call."""
    from pipeline.core import rotations as rot

    return rot.matrix_to_quat(matrices[:, :3, :3])[:, [1, 2, 3, 0]]


class ViewChannels:
    """The view's channels on one SDK context (the file's or the server's)."""

    def __init__(self, context, muscles):
        fox = sdk()
        from foxglove import channels as fc
        from foxglove import messages

        self.fm = messages
        self.tf_robot = fc.FrameTransformsChannel(ch.TOPIC_TF_ROBOT, context=context)
        self.tf_tracker = fc.FrameTransformsChannel(ch.TOPIC_TF_TRACKER, context=context)
        self.scene_robot = fc.SceneUpdateChannel(ch.TOPIC_SCENE_ROBOT, context=context)
        self.scene_markers = fc.SceneUpdateChannel(ch.TOPIC_SCENE_MARKERS, context=context)
        self.scene_arm = fc.SceneUpdateChannel(ch.TOPIC_SCENE_ARM, context=context)
        self.log = fc.LogChannel(ch.TOPIC_LOG, context=context)
        self.plots = {
            topic: fox.Channel(topic, schema=schema, context=context)
            for topic, schema in ch.PLOT_SCHEMAS.items()
        }
        self.plots[ch.TOPIC_EMG] = fox.Channel(
            ch.TOPIC_EMG, schema=ch.emg_schema(muscles), context=context
        )
        self.info = fox.Channel(ch.TOPIC_INFO, context=context)

    # -- transforms ---------------------------------------------------------------------------
    def robot_frames(self, model: DeviceModel, t_ns, q: np.ndarray, cor_m: np.ndarray) -> None:
        """Every URDF link and the CoR at robot samples ``t_ns`` (n,), and the chain's line;
        samples with a NaN joint are left out."""
        ok = np.all(np.isfinite(q), axis=1)
        if not ok.any():
            return
        q, cor_m, t_ns = q[ok], cor_m[ok], np.asarray(t_ns)[ok]
        mats = link_transforms(model, q)
        quats = batch_xyzw(np.concatenate([m for _, _, m in mats])).reshape(len(mats), len(q), 4)
        links = [(p, c, m[:, :3, 3], quats[i]) for i, (p, c, m) in enumerate(mats)]
        origins = np.stack([pose[:, :3, 3] for pose in frame_poses(model, q)], axis=1)
        fm, unit = self.fm, (0.0, 0.0, 0.0, 1.0)
        for k, t in enumerate(t_ns):
            t = int(t)
            tfs = [_transform(fm, t, p, c, xyz[k], qq[k]) for p, c, xyz, qq in links]
            tfs.append(_transform(fm, t, model.base_frame, ch.COR_FRAME, cor_m[k], unit))
            self.tf_robot.log(fm.FrameTransforms(transforms=tfs), log_time=t)
            self.robot_links(model, t, origins[k])

    def tracker_frames(self, t_ns, base: str, T_S_O, poses_s: dict, acromion: str, gh_am_m):
        """S in ``base`` (T_S^O; left out when None: the tracker frame is then a root), each
        sensor in S and GH in the acromion sensor, at tracker samples ``t_ns`` (m,); a sensor
        NaN at a sample is left out there."""
        fm = self.fm
        placed = T_S_O is not None
        T_S_O = np.eye(4) if T_S_O is None else np.asarray(T_S_O)
        s_xyzw = ch.quaternion_xyzw(T_S_O[:3, :3])
        sensors = {
            name: (p, q[:, [1, 2, 3, 0]], np.all(np.isfinite(p), 1) & np.all(np.isfinite(q), 1))
            for name, (p, q) in poses_s.items()
        }
        unit = (0.0, 0.0, 0.0, 1.0)
        for k, t in enumerate(np.asarray(t_ns)):
            t = int(t)
            tfs = (
                [_transform(fm, t, base, ch.TRACKER_FRAME, T_S_O[:3, 3], s_xyzw)] if placed else []
            )
            for name, (p, q, ok) in sensors.items():
                if ok[k]:
                    tfs.append(_transform(fm, t, ch.TRACKER_FRAME, name, p[k], q[k]))
                    if name == acromion and gh_am_m is not None:
                        tfs.append(_transform(fm, t, name, ch.GH_FRAME, gh_am_m, unit))
            self.tf_tracker.log(fm.FrameTransforms(transforms=tfs), log_time=t)

    # -- scene --------------------------------------------------------------------------------
    def robot_joints(self, model: DeviceModel, t_ns: int) -> None:
        """A sphere at each link frame's origin, locked to the frame (it moves with it)."""
        fm = self.fm
        entities = [
            _sphere_entity(fm, t_ns, frame, f"joint/{frame}", JOINT_RADIUS_M, (0.3, 0.35, 0.45))
            for frame in model.frames
        ]
        self.scene_robot.log(fm.SceneUpdate(entities=entities), log_time=t_ns)

    def robot_links(self, model: DeviceModel, t_ns: int, origins: np.ndarray) -> None:
        """The chain as one line through every frame's ``origins`` (f, 3), m, in the base frame,
        at one robot sample (a prismatic joint changes a link's length: drawn per sample)."""
        fm = self.fm
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            thickness=0.012,
            points=[_point(fm, p) for p in origins],
            color=fm.Color(r=0.45, g=0.5, b=0.6, a=1.0),
        )
        ent = fm.SceneEntity(
            timestamp=_stamp(fm, t_ns), frame_id=model.base_frame, id="links", lines=[line]
        )
        self.scene_robot.log(fm.SceneUpdate(entities=[ent]), log_time=t_ns)

    def marker_scene(self, t_ns: int, gh_radius_m: float | None, trunk: str, robot: bool):
        """The GH sphere (the fit's radius, translucent) and centre, the CoR point and the
        trunk sensor's axes."""
        fm = self.fm
        ents = []
        if gh_radius_m is not None:
            ents.append(
                _sphere_entity(
                    fm, t_ns, ch.GH_FRAME, "gh/sphere", gh_radius_m, (0.2, 0.6, 1.0), alpha=0.15
                )  # fmt: skip
            )
            ents.append(_sphere_entity(fm, t_ns, ch.GH_FRAME, "gh/centre", 0.012, (0.1, 0.4, 1.0)))
        if robot:
            ents.append(_sphere_entity(fm, t_ns, ch.COR_FRAME, "cor", 0.012, (1.0, 0.45, 0.1)))
        arrows = [
            fm.ArrowPrimitive(
                pose=fm.Pose(
                    position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                    orientation=fm.Quaternion(x=qx, y=qy, z=qz, w=qw),
                ),
                shaft_length=0.08,
                shaft_diameter=0.006,
                head_length=0.02,
                head_diameter=0.014,
                color=fm.Color(r=cr, g=cg, b=cb, a=1.0),
            )
            for (qx, qy, qz, qw), (cr, cg, cb) in (
                ((0.0, 0.0, 0.0, 1.0), (0.9, 0.1, 0.1)),  # x
                ((0.0, 0.0, 0.7071067811865476, 0.7071067811865476), (0.1, 0.8, 0.1)),  # y
                ((0.0, -0.7071067811865476, 0.0, 0.7071067811865476), (0.1, 0.2, 0.9)),  # z
            )
        ]
        ents.append(
            fm.SceneEntity(
                timestamp=_stamp(fm, t_ns),
                frame_id=trunk,
                id="trunk/axes",
                frame_locked=True,
                arrows=arrows,
            )  # fmt: skip
        )
        self.scene_markers.log(fm.SceneUpdate(entities=ents), log_time=t_ns)

    def upper_arm(self, t_ns: int, frame: str, gh_m: np.ndarray, ua_m: np.ndarray) -> None:
        """The upper-arm segment from the GH centre to the arm sensor, both in ``frame`` (m)."""
        fm = self.fm
        if not (np.all(np.isfinite(gh_m)) and np.all(np.isfinite(ua_m))):
            return
        line = fm.LinePrimitive(
            type=fm.LinePrimitiveLineType.LineStrip,
            thickness=0.02,
            points=[_point(fm, gh_m), _point(fm, ua_m)],
            color=fm.Color(r=0.95, g=0.75, b=0.3, a=1.0),
        )
        ent = fm.SceneEntity(
            timestamp=_stamp(fm, t_ns), frame_id=frame, id="upper_arm", lines=[line]
        )
        self.scene_arm.log(fm.SceneUpdate(entities=[ent]), log_time=t_ns)

    # -- plots and logs ------------------------------------------------------------------------
    def plot(self, topic: str, t_ns: int, t_s: float, **fields) -> None:
        msg = {"t_s": float(t_s), **{k: ch.finite_or_none(v) for k, v in fields.items()}}
        self.plots[topic].log(msg, log_time=int(t_ns))

    def message(self, t_ns: int, text: str, level: str = "Info") -> None:
        fm = self.fm
        self.log.log(
            fm.Log(
                timestamp=_stamp(fm, t_ns),
                level=getattr(fm.LogLevel, level),
                message=text,
                name="exocompat",
            ),
            log_time=int(t_ns),
        )


def _point(fm, p) -> object:
    return fm.Point3(x=float(p[0]), y=float(p[1]), z=float(p[2]))


def _sphere_entity(fm, t_ns, frame, ident, radius_m, rgb, alpha=1.0):
    d = 2.0 * float(radius_m)
    return fm.SceneEntity(
        timestamp=_stamp(fm, t_ns),
        frame_id=frame,
        id=ident,
        frame_locked=True,
        spheres=[
            fm.SpherePrimitive(
                pose=fm.Pose(
                    position=fm.Vector3(x=0.0, y=0.0, z=0.0),
                    orientation=fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
                ),
                size=fm.Vector3(x=d, y=d, z=d),
                color=fm.Color(r=rgb[0], g=rgb[1], b=rgb[2], a=alpha),
            )
        ],
    )
