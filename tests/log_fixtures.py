"""Shared pieces of the synthetic run logs the replay tests write."""

from __future__ import annotations

from collections.abc import Iterable


def two_feet_robot_yaml(name: str, corners: Iterable[str], sole: str = "{side}_foot") -> str:
    """A robot file with feet `l_foot` and `r_foot` (links of those names), whose sole frame
    is `sole` with `{side}` = l or r, and sole corners `{side}_c_<corner>`."""
    corners = list(corners)
    lines = [f"name: {name}", f"urdf: {name}.urdf", "feet:"]
    for side in ("l", "r"):
        names = ", ".join(f"{side}_c_{c}" for c in corners)
        lines.append(f"  {side}_foot: {{link: {side}_foot, sole: {sole.format(side=side)}, "
                     f"toe: {side}_c_{corners[0]}, corners: [{names}]}}")
    return "\n".join(lines) + "\n"
