"""``srwbc-viz verify``: the paper's claims measured on any robot (issue 23). :mod:`.geometry` (the robot's
end-effectors, chains and reach), :mod:`.settings` (sizes and thresholds, ``[verify]`` of robot.toml),
:mod:`.plan` (the experiments as scenario files), :mod:`.execute` (the runs and the command), :mod:`.claims`
(the claims from the logs), :mod:`.report` (report.md, claims.json)."""

__all__ = ["verify"]


def __getattr__(name: str):
    # verify is imported on first use, so that robot/keys.py can read .settings (the [verify] table's keys,
    # declared in robot.toml's schema) without the runs' imports, which import config in turn
    if name == "verify":
        from srwbc_viz.verify.execute import verify

        return verify
    raise AttributeError(name)
