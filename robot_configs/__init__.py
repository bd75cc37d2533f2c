"""Robot descriptions: joint tables, the project's own MJCF models and policy observation specs."""

from bat_deploy.core.joints import JointTable
from robot_configs.g1_29dof import G1_29DOF, MJCF_PATH

ROBOTS: dict[str, JointTable] = {"g1": G1_29DOF, "g1_29dof": G1_29DOF}
"""Registry of supported robots by CLI name."""


def get_robot(name: str) -> JointTable:
    """Joint table of a robot by name; raises KeyError listing the valid names."""
    try:
        return ROBOTS[name]
    except KeyError:
        raise KeyError(f"unknown robot {name!r}; choose one of: {', '.join(sorted(ROBOTS))}") from None


__all__ = ["G1_29DOF", "MJCF_PATH", "ROBOTS", "JointTable", "get_robot"]
