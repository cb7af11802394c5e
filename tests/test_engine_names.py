"""The engine stays generic: no task, robot, environment or vehicle name inside `contactplan/`.

Names are taken from the files that own them (every task, environment and robot file and the
robots' URDFs: phase, body, region, surface, point, foot, frame, link and joint names) plus a
fixed list of words from the reference behaviour. Three rules, because some of those names
are also plain English ("seat", "chest", "standing") that a comment may well use:

- a fixed word (`atlas`, `car`, `polaris`...) may not appear anywhere, comments included;
- a derived name that cannot be an English word (it has an underscore, a digit, a dot or a
  capital: `l_leg_kny`, `R_KNEE`, `seat_jig.top`) may not appear anywhere;
- a derived plain word may not be a whole string literal of the code (`"chest"`).

Generic vocabulary of the engine itself (`pelvis`, `torso`, `base_link`, `ground`...) is
allowed: those are the spec's own words, not any robot's.
"""

from __future__ import annotations

import io
import re
import tokenize
from pathlib import Path

import pytest
import yaml

from contactplan.spec.errors import SpecError
from contactplan.spec.robot import RobotSpec
from contactplan.spec.urdf_info import read_urdf
from contactplan.spec.urdf_source import locate_urdf
from contactplan.spec.yaml_source import load_yaml

ROOT = Path(__file__).resolve().parents[1]
ENGINE = ROOT / "contactplan"
FIXED_WORDS = {
    "atlas",
    "polaris",
    "ranger",
    "car",
    "cars",
    "vehicle",
    "vehicles",
    "egress",
    "drc",
    "dashboard",
    "jvrc",
    "jvrc1",
    "talos",
    "utorso",
    "ihmc",
}
# the spec's and the engine's own words (field names, roles, the ground plane, box faces)
GENERIC = {
    "pelvis",
    "torso",
    "base_link",
    "ground",
    "top",
    "bottom",
    "front",
    "back",
    "left",
    "right",
    "head",
    "foot",
    "feet",
    "hand",
    "hands",
    "toe",
    "sole",
    "knee",
    "elbow",
    "wrist",
    "ground.top",
}


def _yaml_files(folder: str) -> list[Path]:
    # scratch files of a work session start with '_' and are not part of the project
    return [p for p in sorted((ROOT / folder).rglob("*.yaml")) if not p.name.startswith("_")]


def _robot_names(path: Path) -> set[str]:
    data = yaml.safe_load(path.read_text())
    names = {data["name"], data["base_link"], data["torso_link"]}
    for key in ("points", "hands"):
        for name, frame in (data.get(key) or {}).items():
            names |= {name, frame}
    for name, foot in (data.get("feet") or {}).items():
        names |= {name, foot["link"], foot["sole"], foot["toe"], *foot["corners"]}
    names |= set(data.get("frames") or {})
    names |= set((data.get("collision") or {}).get("links") or {})
    source = load_yaml(path)
    try:
        urdf = locate_urdf(RobotSpec.model_validate(source.data), path, source)
    except SpecError:  # a robot whose URDF package is not installed: its file's names only
        return names
    info = read_urdf(urdf)
    return names | set(info.links) | {j.name for j in info.joints}


def specific_names() -> set[str]:
    """Every name the task, environment and robot files (and URDFs) define."""
    names: set[str] = set()
    for path in _yaml_files("tasks"):
        data = yaml.safe_load(path.read_text())
        names.add(data["name"])
        names |= {phase["name"] for phase in data.get("phases", [])}
    for path in _yaml_files("environments"):
        data = yaml.safe_load(path.read_text())
        names.add(data["name"])
        for body in data.get("bodies", []):
            names.add(body["name"])
            names |= {
                f"{body['name']}.{face}"
                for face in ("top", "bottom", "front", "back", "left", "right")
            }
        names |= set(data.get("regions") or {})
    for path in _yaml_files("robots"):
        if path.name == "robot.yaml":
            names |= _robot_names(path)
    return {n for n in names if n and n not in GENERIC}


def _is_identifier_like(name: str) -> bool:
    return bool(re.search(r"[_.0-9A-Z]", name))


def _words(names: set[str]) -> re.Pattern[str]:
    """One case-insensitive pattern matching any of `names` as a whole word."""
    alternatives = "|".join(re.escape(n) for n in sorted(names, key=len, reverse=True))
    return re.compile(rf"(?<![A-Za-z0-9_])({alternatives})(?![A-Za-z0-9_])", re.IGNORECASE)


def _string_literals(text: str) -> list[tuple[int, str]]:
    out = []
    for token in tokenize.generate_tokens(io.StringIO(text).readline):
        if token.type == tokenize.STRING:
            body = re.sub(r"^[rbuRBUfF]*('''|\"\"\"|'|\")", "", token.string)
            out.append(
                (token.start[0], body[: -3 if token.string.endswith(("'''", '"""')) else -1])
            )
    return out


def offenders(files: list[Path], names: set[str], root: Path = ROOT) -> list[str]:
    """`file:line: name` of every forbidden name in `files` (paths relative to `root`)."""
    everywhere = _words(FIXED_WORDS | {n for n in names if _is_identifier_like(n)})
    literal = {n.lower() for n in names if not _is_identifier_like(n)}
    found = []
    for path in files:
        text = path.read_text(encoding="utf-8")
        rel = path.relative_to(root)
        for match in everywhere.finditer(text):
            line = text.count("\n", 0, match.start()) + 1
            found.append(f"{rel}:{line}: {match.group(1)}")
        for line, value in _string_literals(text):
            if value.lower() in literal:
                found.append(f"{rel}:{line}: '{value}'")
    return found


def test_names_are_derived_from_the_project_files() -> None:
    names = specific_names()
    # one of each kind, so that a broken derivation cannot make the check vacuous
    expected = {
        "tasks/car_egress.yaml": ["car_egress", "right_foot_out"],
        "environments/polaris_ranger.yaml": ["polaris_ranger", "seat_jig", "seat_jig.top"],
        "robots/atlas/robot.yaml": ["back_bkz", "l_foot_toe", "l_foot", "pelvis_bottom"],
        "tasks/chair_sit_to_stand.yaml": ["chair_sit_to_stand", "hands_and_feet", "seated"],
        "environments/chair.yaml": ["armchair", "left_armrest", "left_grip", "seat"],
    }
    for file, wanted in expected.items():
        if (ROOT / file).is_file():
            assert set(wanted) <= names, (file, set(wanted) - names)
    assert not names & GENERIC


def test_the_check_finds_a_planted_name(tmp_path: Path) -> None:
    planted = tmp_path / "planted.py"
    planted.write_text('"""Nothing here."""\n\nLINK = "seat"  # a car\nJOINT = "l_leg_kny"\n')
    found = offenders([planted], {"seat", "l_leg_kny", "chest"}, root=tmp_path)
    assert sorted(found) == ["planted.py:3: 'seat'", "planted.py:3: car", "planted.py:4: l_leg_kny"]


def test_engine_has_no_task_robot_or_vehicle_names() -> None:
    names = specific_names()
    files = sorted(ENGINE.rglob("*.py"))
    assert len(files) > 20
    found = offenders(files, names)
    if found:
        pytest.fail(
            "task-, robot- or vehicle-specific names in the engine (move them to "
            "tasks/, robots/ or environments/):\n" + "\n".join(found)
        )
