"""``srwbc-viz verify``: the paper's claims measured on any robot (issue 23). :mod:`.geometry` (the robot's
end-effectors, chains and reach), :mod:`.settings` (sizes and thresholds, ``[verify]`` of robot.toml),
:mod:`.plan` (the experiments as scenario files), :mod:`.execute` (the runs and the command), :mod:`.claims`
(the claims from the logs), :mod:`.report` (report.md, claims.json)."""

from srwbc_viz.verify.execute import verify

__all__ = ["verify"]
