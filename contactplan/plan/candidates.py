"""The candidates of a phase: sampled contact locations x nominal poses.

Descriptors are small picklable records, so candidates can be solved in any process; the
same descriptor always gives the same problem, which keeps parallel and serial runs equal.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from contactplan.model.environment import Environment
from contactplan.model.robot import RobotModel, quat_from_rpy
from contactplan.plan.sampling import sample_rectangle
from contactplan.spec.errors import SpecError
from contactplan.spec.project import LoadedTask
from contactplan.spec.task import NominalPoseSpec, PhaseSpec, RegionSampling


@dataclass(frozen=True)
class CandidateDescriptor:
    """Which phase, which sampled contact locations, which nominal pose."""

    phase: int
    index: int
    nominal: int
    locations: tuple[tuple[int, tuple[float, float]], ...]  # (contact index, (u, v))
    q_nominal: tuple[float, ...]

    @property
    def id(self) -> str:
        return f"{self.phase}/{self.index}"


def region_samples(env: Environment, sampling: RegionSampling) -> np.ndarray:
    """(n, 2) Halton locations (u, v) of a contact region."""
    if sampling.name is not None:
        region = env.regions[sampling.name]
        center, size = region.center, region.size
    else:
        assert sampling.size is not None
        center, size = np.asarray(sampling.center or (0.0, 0.0)), np.asarray(sampling.size)
    return sample_rectangle(center, size, sampling.samples, sampling.skip, sampling.scramble,
                            sampling.seed)


def nominal_configurations(loaded: LoadedTask, robot: RobotModel) -> list[list[np.ndarray]]:
    """Every phase's nominal configurations, resolving `like` and inherited base poses."""
    task = loaded.task
    source = loaded.sources["task"]
    resolved: dict[str, list[np.ndarray]] = {}
    out: list[list[np.ndarray]] = []
    previous: np.ndarray | None = None
    for p, phase in enumerate(task.phases):
        poses = []
        for n, nominal in enumerate(phase.nominal):
            q = _nominal(robot, nominal, resolved, previous)
            if q is None:
                raise SpecError([source.problem(("phases", p, "nominal", n),
                                                "the first nominal pose needs a 'base' pose")])
            poses.append(q)
        resolved[phase.name] = poses
        previous = poses[0]
        out.append(poses)
    return out


def _nominal(robot: RobotModel, nominal: NominalPoseSpec, resolved: dict[str, list[np.ndarray]],
             previous: np.ndarray | None) -> np.ndarray | None:
    """Start from `like` (or the previous phase), then apply this pose's base and joints."""
    start = resolved[nominal.like][0] if nominal.like is not None else previous
    if start is None and nominal.base is None:
        return None
    q = robot.neutral() if start is None else start.copy()
    if nominal.base is not None:
        q[:3] = nominal.base.position
        q[3:7] = quat_from_rpy(nominal.base.rpy)
    for name, value in nominal.joints.items():
        q[7 + robot.joint_index(name)] = value
    return q


def phase_candidates(loaded: LoadedTask, env: Environment, phase_index: int,
                     nominals: list[np.ndarray]) -> list[CandidateDescriptor]:
    """All candidates of one phase: product of its region samples, times its nominal poses."""
    phase: PhaseSpec = loaded.task.phases[phase_index]
    sampled = [(k, region_samples(env, c.region)) for k, c in enumerate(phase.contacts)
               if c.region is not None]
    combos = itertools.product(*[[(k, tuple(map(float, uv))) for uv in samples]
                                 for k, samples in sampled]) if sampled else [()]
    out = []
    index = 0
    for combo in combos:
        for n, q in enumerate(nominals):
            out.append(CandidateDescriptor(phase_index, index, n, tuple(combo),
                                           tuple(float(v) for v in q)))
            index += 1
    return out
