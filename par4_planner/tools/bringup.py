"""``bringup``: start the par4 stack as separate processes from one params file; stop it cleanly.

The pip install has no ``ros2 launch``; this does its job for the par4 nodes
(``launch/par4.launch.py`` is the same stack for full ROS installs). The nodes start in the
order driver → state → planner → conveyor_sim, each after the one before it printed its
readiness line; every line a node prints is shown prefixed with its name, and bringup prints
one line per node as it becomes ready and one ``all ready`` line. Then it supervises:

- a node that does not become ready within ``--timeout``, or that ends at any time, stops the
  others; bringup exits 1 naming it, with its exit status and its last output lines;
- SIGINT (Ctrl-C), SIGTERM or SIGHUP stops the nodes in reverse order, each with SIGINT, then
  SIGTERM after ``--stop-timeout``, then SIGKILL (a node not ready yet: SIGTERM first); bringup
  exits 0 when every node ended cleanly, else 1. A second signal while stopping skips to the
  next, harder signal.

The children run in process groups of their own with a parent-death signal, so none outlives
bringup, even when bringup itself is killed with SIGKILL.

The driver is started with ``-p auto_start:=true`` (it configures and activates itself; its
readiness line is printed only once active). The default node set is driver, state and planner
(when its executable is installed; bringup says so when it is not), plus conveyor_sim with
``--world``.

Usage: ``bringup [--params FILE] [--nodes driver,state,planner] [--world] [--timeout S]``
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

from par4_driver.errors import Par4Error
from par4_driver.model.config import default_config_path
from par4_planner.ros.processes import (
    NodeProcess,
    Readiness,
    StopTimeouts,
    describe_exit,
    is_installed,
    ros_command,
)

__all__ = ["NODES", "Bringup", "BringupError", "NodeSpec", "main", "select_nodes"]


class BringupError(Par4Error):
    """The requested stack cannot be started (unknown or missing node, missing params file)."""


@dataclass(frozen=True, slots=True)
class NodeSpec:
    """One node of the stack: its executable, its readiness line, its extra ROS arguments."""

    name: str  #: executable in lib/par4_driver (``ros2 run par4_driver <name>``)
    ready: str  #: regex of the output line that says the node is ready
    ros_args: tuple[str, ...] = ()  #: after ``--ros-args --params-file FILE``


#: The stack, in start order.
NODES: tuple[NodeSpec, ...] = (
    NodeSpec("driver", r"active: control loop running", ("-p", "auto_start:=true")),
    NodeSpec("state", r"state node ready"),
    # ready once it has the robot at the place station (it moves it there from wherever the
    # driver holds it): a world started at "planner ready" fed objects the robot, still on its
    # way, could not pick yet
    NodeSpec("planner", r"picking resumes"),
    NodeSpec("conveyor_sim", r"conveyor_sim ready"),
)
_BY_NAME = {spec.name: spec for spec in NODES}
DEFAULT_NODES = ("driver", "state", "planner")
OPTIONAL_BY_DEFAULT = ("planner",)  # in the default set only when installed
WORLD_NODE = "conveyor_sim"
DEFAULT_STOP = StopTimeouts()
TAIL_LINES = 20  # output lines of a failed node repeated in the failure report
KEEP_LINES = 200  # output lines kept per node (the rest was already shown)


def select_nodes(
    requested: Sequence[str] | None,
    *,
    world: bool = False,
    installed: Callable[[str], bool] = is_installed,
) -> tuple[list[NodeSpec], list[str]]:
    """The nodes to start, in start order, and notes for the user (nodes left out and why).

    ``requested`` None means the default set: driver, state, planner if installed; ``world``
    adds conveyor_sim. A node asked for by name (or by ``world``) must be installed.

    Raises:
        BringupError: an unknown name (the message lists the known ones) or a node whose
            executable is not installed.
    """
    notes: list[str] = []
    names = list(DEFAULT_NODES if requested is None else requested)
    unknown = [n for n in names if n not in _BY_NAME]
    if unknown:
        raise BringupError(
            f"unknown node {', '.join(repr(n) for n in unknown)}: known nodes are "
            f"{', '.join(_BY_NAME)}"
        )
    if not names:
        raise BringupError(f"no node to start: name some of {', '.join(_BY_NAME)}")
    if requested is None:
        for name in OPTIONAL_BY_DEFAULT:
            if not installed(name):
                names.remove(name)
                notes.append(
                    f"{name} is not installed (no lib/par4_driver/{name}): starting without it"
                )
    if world and WORLD_NODE not in names:
        names.append(WORLD_NODE)
    missing = [n for n in names if not installed(n)]
    if missing:
        raise BringupError(
            f"not installed: {', '.join(missing)} (no lib/par4_driver/<name> on "
            "AMENT_PREFIX_PATH; run 'make setup', or leave it out with --nodes)"
        )
    order = [spec.name for spec in NODES]
    return [_BY_NAME[n] for n in sorted(set(names), key=order.index)], notes


def default_params_file() -> Path:
    """The installed ``config/nodes.yaml`` (share/par4_driver/config)."""
    return default_config_path("nodes.yaml")


class Bringup:
    """Start the nodes in order, wait for each to be ready, supervise, stop in reverse order."""

    def __init__(
        self,
        nodes: Sequence[NodeSpec],
        params_file: Path,
        *,
        timeout: float = 30.0,
        stop_timeouts: StopTimeouts = DEFAULT_STOP,
        out: TextIO = sys.stdout,
        err: TextIO = sys.stderr,
    ) -> None:
        self.nodes = list(nodes)
        self.params_file = params_file
        self.timeout = timeout
        self.stop_timeouts = stop_timeouts
        self.procs: list[NodeProcess] = []
        self._out = out
        self._err = err
        self._print_lock = threading.Lock()
        self._width = max(len(n.name) for n in [*self.nodes, NodeSpec("bringup", "")])
        self._signals: list[int] = []  # appended by the signal handler, read by the main loop

    # -- output ------------------------------------------------------------------------------

    def _write(self, stream: TextIO, who: str, text: str) -> None:
        with self._print_lock:
            try:
                stream.write(f"[{who}]{' ' * (self._width - len(who))} {text}\n")
                stream.flush()
            except (BrokenPipeError, ValueError):  # nobody reads any more: keep supervising
                pass

    def echo(self, who: str, text: str, *, error: bool = False) -> None:
        """Print one line on behalf of ``who`` (a process of the caller's), prefixed alike."""
        self._write(self._err if error else self._out, who, text)

    def say(self, text: str) -> None:
        """Print one line of bringup's own on stdout."""
        self._write(self._out, "bringup", text)

    def complain(self, text: str) -> None:
        """Print one line of bringup's own on stderr."""
        self._write(self._err, "bringup", text)

    # -- signals -----------------------------------------------------------------------------

    def on_signal(self, signum: int, frame: object = None) -> None:
        """Signal handler: record the signal; the main loop acts on it (nothing else here)."""
        self._signals.append(signum)

    @property
    def stop_requested(self) -> bool:
        return bool(self._signals)

    # -- the run -----------------------------------------------------------------------------

    def start(self) -> str | None:
        """Start the nodes in order, each ready before the next; return the name of the one
        that failed (it was reported), or None. The caller stops them (``stop_all``)."""
        t0 = time.monotonic()
        failed = self._start_all()
        if failed is None and not self.stop_requested:
            names = ", ".join(p.name for p in self.procs)
            self.say(f"all ready: {names} ({time.monotonic() - t0:.1f} s); Ctrl-C stops")
        return failed

    def ended(self) -> NodeProcess | None:
        """A started node that has ended (it should not have), or None."""
        return self._ended()

    def run(self) -> int:
        """Start, supervise until a signal or a failure, stop; return the exit status."""
        failed = self.start()
        if failed is None and not self.stop_requested:
            failed = self._supervise()
        if failed is None:
            sig = signal.Signals(self._signals[0]).name
            self.say(f"{sig}: stopping {', '.join(p.name for p in reversed(self.procs))}")
        clean = self.stop_all()
        if failed is not None:
            return 1
        if clean:
            self.say("all stopped cleanly")
            return 0
        self.complain("not every node ended cleanly (see above)")
        return 1

    def _start_all(self) -> str | None:
        """Start the nodes in order; return the name of the one that failed, None if none did."""
        for spec in self.nodes:
            if self.stop_requested:
                return None
            argv = ros_command(spec.name, self.params_file, spec.ros_args)
            try:
                proc = NodeProcess(
                    spec.name,
                    argv,
                    ready=spec.ready,
                    on_line=lambda line, who=spec.name: self._write(self._out, who, line),
                    keep=KEEP_LINES,
                )
            except OSError as err:
                self.complain(f"{spec.name} could not be started ({argv[0]}): {err}")
                return spec.name
            earlier = list(self.procs)
            self.procs.append(proc)
            # a node started before may end while this one starts: that ends the wait too
            outcome = proc.wait_ready(
                self.timeout,
                abort=lambda before=earlier: (
                    self.stop_requested or self._ended(before) is not None
                ),
            )
            if outcome is Readiness.ABORTED and (ended := self._ended(earlier)) is not None:
                self._report(ended, f"ended while {spec.name} was starting")
                return ended.name
            if outcome is Readiness.READY:
                self.say(
                    f"{spec.name} ready (pid {proc.pid}, {time.monotonic() - proc.started:.1f} s)"
                )
            elif outcome is Readiness.EXITED:
                self._report(proc, "ended while starting")
                return spec.name
            elif outcome is Readiness.TIMED_OUT:
                self._report(proc, f"did not print /{spec.ready}/ within {self.timeout:g} s")
                return spec.name
        return None

    def _ended(self, procs: Sequence[NodeProcess] | None = None) -> NodeProcess | None:
        """The first node of ``procs`` (default: all started) that has ended, if any."""
        return next(
            (p for p in (self.procs if procs is None else procs) if p.returncode is not None), None
        )

    def _supervise(self, poll: float = 0.05) -> str | None:
        """Wait for a signal (None) or a node's end (its name)."""
        while not self.stop_requested:
            ended = self._ended()
            if ended is not None:
                self._report(ended, "ended")
                return ended.name
            time.sleep(poll)
        return None

    def _report(self, proc: NodeProcess, what: str) -> None:
        """Say which node failed, how, and what it printed last; on stderr."""
        status = describe_exit(proc.returncode)
        self.complain(f"{proc.name} (pid {proc.pid}) {what}: {status}; stopping the others")
        self.complain(f"last output of {proc.name}:")
        for line in proc.tail(TAIL_LINES):
            self._write(self._err, proc.name, line)

    def stop_all(self) -> bool:
        """Stop every started node in reverse order; return whether all ended cleanly.

        A node that is not ready yet gets SIGTERM first, not SIGINT: it may still be importing,
        before its handlers are installed, where SIGINT ends Python with a traceback and
        status 1 but SIGTERM simply ends it. Clean is exit status 0, or, for such a node, the
        end by that SIGTERM.
        """
        clean = True
        seen = len(self._signals)
        for proc in reversed(self.procs):
            was_running = proc.returncode is None
            was_ready = proc.ready.is_set()
            t = time.monotonic()

            def hurry(name: str = proc.name) -> bool:
                nonlocal seen
                if len(self._signals) > seen:  # another Ctrl-C: the next signal, now
                    seen = len(self._signals)
                    self.say(f"signal received again: hurrying {name}")
                    return True
                return False

            code = proc.stop(self.stop_timeouts, hurry=hurry, skip_sigint=not was_ready)
            sent = proc.stop_signal
            interrupted = not was_ready and sent is signal.SIGTERM and code == -signal.SIGTERM
            if was_running:
                how = f"after {sent.name}" if sent is not None else "on its own"
                when = " while starting" if not was_ready else ""
                self.say(
                    f"{proc.name} stopped{when}: {describe_exit(code)} {how} "
                    f"({time.monotonic() - t:.1f} s)"
                )
            clean = clean and (code == 0 or interrupted)
        return clean


def _parse_nodes(text: str) -> list[str]:
    return [n.strip() for n in text.split(",") if n.strip()]


def parser() -> argparse.ArgumentParser:
    """The command line of ``bringup``."""
    ap = argparse.ArgumentParser(
        prog="bringup",
        description="Start the par4 nodes as separate processes from one params file; "
        "Ctrl-C stops them all.",
    )
    ap.add_argument(
        "--params",
        type=Path,
        default=None,
        metavar="FILE",
        help="ROS params file for every node (default: the installed config/nodes.yaml)",
    )
    ap.add_argument(
        "--nodes",
        type=_parse_nodes,
        default=None,
        metavar="A,B",
        help=f"nodes to start, of {', '.join(_BY_NAME)} (default: driver,state,planner; "
        "planner only when installed)",
    )
    ap.add_argument("--world", action="store_true", help="also start conveyor_sim")
    ap.add_argument(
        "--timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="seconds each node has to become ready (default 30)",
    )
    ap.add_argument(
        "--stop-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds a node has to end after SIGINT before SIGTERM (default 10)",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``bringup`` executable."""
    ap = parser()
    args = ap.parse_args(argv)
    if args.timeout <= 0 or args.stop_timeout <= 0:
        ap.error("--timeout and --stop-timeout must be > 0")
    try:
        nodes, notes = select_nodes(args.nodes, world=args.world)
        params = args.params if args.params is not None else default_params_file()
        if not params.is_file():
            raise BringupError(f"params file {params} does not exist")
    except Par4Error as err:
        print(f"bringup: error: {err}", file=sys.stderr)
        return 2
    bringup = Bringup(
        nodes,
        params.resolve(),
        timeout=args.timeout,
        stop_timeouts=StopTimeouts(sigint=args.stop_timeout),
    )
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, bringup.on_signal)
    for note in notes:
        bringup.say(note)
    bringup.say(f"params {params}; starting {', '.join(n.name for n in nodes)}")
    return bringup.run()


if __name__ == "__main__":
    raise SystemExit(main())
