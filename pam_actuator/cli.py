# Copyright 2026 The pam_actuator Authors. Licensed under the Apache License, Version 2.0.
"""``pam-actuator``: the tool CLI (bring-up, setpoints, recording, experiments, plots).

Each subcommand lives in :mod:`pam_actuator.commands` as a module with ``add_parser(sub)`` and
``run(args) -> int``.  Bad input ends with one line on stderr naming what was wrong and what is
allowed, and exit code 2; nothing is written on a refused run.  A closed stdout (``| head``)
ends the command quietly with status 141.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import signal
import sys
import threading

# nothing heavy at import: a Ctrl-C while the commands' modules load (numpy, scipy, rclpy:
# a second or more) is caught in main, as any later one is

__all__ = ['COMMANDS', 'build_parser', 'main']

#: Subcommand modules under pam_actuator.commands, in the order of ``--help``.
COMMANDS = ('experiment', 'params', 'bringup', 'setpoint', 'record', 'plot', 'identify',
            'excite', 'tune', 'bench', 'emulate', 'calibrate')


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(
        prog='pam-actuator',
        description='Torque and variable stiffness control of an antagonistic PAM pair.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    for name in COMMANDS:
        module = importlib.import_module(f'pam_actuator.commands.{name}')
        module.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``pam-actuator``: exit 2 with one line for bad input, 130 for Ctrl-C
    (also while the modules load), 141 for a closed stdout."""
    with _noting_sigint() as interrupted:
        return _main(argv, interrupted)


def _main(argv: list[str] | None, interrupted: list[bool]) -> int:
    command = ''
    try:
        from .core.params import ParameterError
        from .core.robot import RobotFileError
        from .errors import UsageError
        from .sim.scenarios import ScenarioError

        parser = build_parser()
        args = parser.parse_args(argv)
        command = f' {args.command}'
        try:
            code = int(args.run(args) or 0)
            sys.stdout.flush()                 # a closed pipe shows here, not at exit
            return code
        except BrokenPipeError:
            return _closed_pipe()
        except (ParameterError, RobotFileError, ScenarioError, UsageError) as e:
            print(f'pam-actuator{command}: error: {e}', file=sys.stderr)
            return 2
    except (KeyboardInterrupt, Exception) as e:
        # a Ctrl-C inside an extension module's import comes out as that module's error
        # (numpy: "ImportError: PyCapsule_Import could not import module ..."): after a
        # SIGINT, any error is the interrupt
        if not (isinstance(e, KeyboardInterrupt) or interrupted):
            raise
        print(f'pam-actuator{command}: interrupted', file=sys.stderr)
        return 130


@contextlib.contextmanager
def _noting_sigint():
    """Where SIGINT has Python's default handler: one that also notes it, for the block.
    Yields the list that a SIGINT appends to (empty while none came)."""
    came: list[bool] = []
    if (signal.getsignal(signal.SIGINT) is not signal.default_int_handler
            or threading.current_thread() is not threading.main_thread()):
        yield came           # the caller's own handler, or a thread that cannot set one
        return

    def on_sigint(signum, frame):
        came.append(True)
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, on_sigint)
    try:
        yield came
    finally:
        if signal.getsignal(signal.SIGINT) is on_sigint:
            signal.signal(signal.SIGINT, signal.default_int_handler)


def _closed_pipe() -> int:
    """The reader of stdout went away (``pam-actuator ... | head -1``): end quietly with
    status 141 (128 + SIGPIPE), as a Unix tool killed by the signal would."""
    import os

    # whatever is still buffered would fail again at exit: send it nowhere
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)
    return 141


if __name__ == '__main__':
    sys.exit(main())
