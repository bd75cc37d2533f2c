"""``bat-deploy check [BUNDLE] [--robot g1] [--interface IF [--lowstate-crc off]]``: the bundle report as a
table, and with an interface the pre-flight check of the G1 link. Nothing is published; exit 0 when clean,
1 otherwise."""

from __future__ import annotations

import sys
from typing import Any

from bat_deploy.config.bundle_checks import FAIL, OK, WARN, check_bundle
from robot_configs import get_robot


def check_main(bundle: str | None, robot: str | None, *, console: Any = None, runs: int = 200,
               interface: str | None = None, domain: int | None = None, link_s: float = 2.0,
               port_base: int | None = None, lowstate_crc: bool = True) -> int:
    """``bat-deploy check``: print the report as a table; 0 when clean, 1 when any check failed. With
    ``interface``, also the pre-flight check of the G1 link on that NIC (``bat_deploy.backends.dds.link_check``;
    nothing is published)."""
    from rich.console import Console
    from rich.markup import escape
    from rich.table import Table

    if console is None:  # piped or captured output gets a table wide enough not to wrap
        console = Console() if sys.stdout.isatty() else Console(width=160)
    label, report = check_bundle(bundle, robot, runs)
    if interface is not None:
        from bat_deploy.backends.dds.link_check import check_link

        dom = domain if domain is not None else (1 if interface == "lo" else 0)
        with console.status(f"listening to the G1 on {interface}, domain {dom} ..."):
            check_link(interface, dom, get_robot(robot or "g1"), report.add, seconds=link_s, port_base=port_base,
                       lowstate_crc=lowstate_crc)
    style = {OK: "green", WARN: "yellow", FAIL: "bold red"}
    t = Table(title=f"bat-deploy check {label}" + (f" --robot {robot}" if robot else ""), show_lines=False)
    for col in ("subject", "check", "result", "detail"):
        t.add_column(col, overflow="fold")
    for f in report.findings:
        t.add_row(escape(f.subject), f.check, f"[{style[f.status]}]{f.status}[/]", escape(f.detail))
    console.print(t)
    problems = report.problems
    warns = sum(f.status == WARN for f in report.findings)
    if problems:
        console.print(f"[bold red]{len(problems)} problem(s)[/] ({warns} warning(s)); nothing was moved:")
        for i, f in enumerate(problems, 1):
            console.print(f"  {i}. {escape(f'[{f.subject}] {f.check}: {f.detail}')}")
        return 1
    what = "bundle and link OK" if interface is not None else "bundle OK"
    console.print(f"[green]{what}[/] ({len(report.findings)} checks, {warns} warning(s))")
    return 0


__all__ = ["check_main"]
