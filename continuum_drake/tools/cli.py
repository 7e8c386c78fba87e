"""``continuum-drake``: the project's command line (``pyproject.toml`` installs it).

    continuum-drake slave  --experiment unknown_obstacle --delay 0.1 --summary slave.json
    continuum-drake master --experiment unknown_obstacle --delay 0.1 --summary master.json
    continuum-drake emulate haptoct            # prints the pty it serves, e.g. /dev/pts/3
    continuum-drake emulate octarm
    continuum-drake hardware --haptoct /dev/pts/3 --octarm /dev/pts/4 --duration 20
    continuum-drake identify --bag lab_run --mapping mapping.yaml --out fitted

``master`` runs the HaptOct side and ``slave`` the OctArm side of a teleoperation experiment as
real-time programs over LCM (``continuum_drake.experiments.distributed``); start them in any
order, in two terminals or on two machines. The shared key comes from ``CONTINUUM_DRAKE_KEY``,
the file named by ``CONTINUUM_DRAKE_KEY_FILE`` or ``--key-file``, never from the command line.
``emulate`` serves an emulated device on a pseudo-terminal and ``hardware`` runs the PC between
a HaptOct and an OctArm on serial lines (``continuum_drake.experiments.hardware``,
``docs/haptoct_protocol.md``). ``identify`` fits a model's stiffness, damping and torque scale
to a rosbag2 recording (``data.bag_identification``, ``docs/data.md``).
Exit status: 0 done, 2 bad arguments or settings, 3 no peer (or device) within the wait timeout,
4 the two machines' clocks differ by more than the watchdog's margin.
"""

import argparse
import io
import json
import logging
import math
import os
import sys
import warnings
from dataclasses import replace
from typing import NoReturn, Optional

import numpy as np

from continuum_drake.config_io import load_config, save_config
from continuum_drake.control_settings import LAWS
from continuum_drake.distributed import KEY_FILE_VARIABLE, KEY_VARIABLE, load_key
from continuum_drake.experiments.distributed import (
    DISTRIBUTED_CHANNELS,
    OPERATORS,
    PACINGS,
    SIDES,
    ClockSkew,
    DistributedConfig,
    run_side,
)
from continuum_drake.experiments.hardware import (
    DEVICES,
    EmulatorConfig,
    HardwareTeleopConfig,
    run_emulator,
    run_hardware_teleoperation,
)
from continuum_drake.experiments.teleoperation import EXPERIMENTS
from continuum_drake.outputs import write_bytes_atomic, write_text_atomic
from continuum_drake.sensing import SENSING
from continuum_drake.slave import FEEDFORWARDS
from continuum_drake.teleop import CHANNELS

OPTIONS = {
    "lcm_url": str,
    "experiment": str,
    "delay": float,
    "jitter": float,
    "loss": float,
    "seed": int,
    "duration": float,
    "session_id": int,
    "wait_timeout": float,
    "channel": str,
    "operator": str,
    "meshcat_port": int,
    "haptoct": str,
    "octarm": str,
    "sensing": str,
    "law": str,
    "feedforward": str,
    "master_pacing": str,
    "cpu": int,
    "clock_offset": float,
    "bag": str,
    "foxglove_port": int,
}
"""DistributedConfig fields that have a command-line option (``--lcm-url`` for ``lcm_url``;
``--pacing`` for ``master_pacing``)."""


def _add_recording_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bag", metavar="DIR", help="record the run as a rosbag2 folder (MCAP; docs/data.md)"
    )
    parser.add_argument(
        "--foxglove",
        dest="foxglove_port",
        metavar="PORT",
        type=int,
        help="serve the recorded topics live to Foxglove on this port (0: a free one)",
    )


def _parser():
    parser = argparse.ArgumentParser(prog="continuum-drake", description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(
        dest="command", required=True, metavar="{master,slave,emulate,hardware}"
    )
    defaults = DistributedConfig()
    for side in SIDES:
        sub = commands.add_parser(
            side, help=f"run the {side} side of a distributed teleoperation experiment"
        )
        sub.add_argument(
            "--experiment",
            choices=EXPERIMENTS,
            help=f"2.2.9's experiment (default {defaults.experiment})",
        )
        sub.add_argument(
            "--delay", type=float, help=f"emulated one-way delay [s] (default {defaults.delay:g})"
        )
        sub.add_argument(
            "--jitter", type=float, help="emulated extra delay per message, uniform in [0, J] [s]"
        )
        sub.add_argument("--loss", type=float, help="emulated message loss probability in [0, 1)")
        sub.add_argument("--seed", type=int, help="seed of the emulated jitter and loss")
        sub.add_argument(
            "--duration", type=float, help="run length [s] (default: the experiment's)"
        )
        sub.add_argument(
            "--channel",
            choices=DISTRIBUTED_CHANNELS,
            help=f"teleoperation channel, the same on both sides (default {defaults.channel})",
        )
        sub.add_argument("--lcm-url", help=f"LCM URL (default {defaults.lcm_url})")
        sub.add_argument(
            "--session",
            dest="session_id",
            type=int,
            help=f"session id shared by master and slave (default {defaults.session_id})",
        )
        sub.add_argument(
            "--wait-timeout",
            type=float,
            help=f"how long to wait for the peer [s] (default {defaults.wait_timeout:g})",
        )
        if side == "master":
            sub.add_argument(
                "--operator",
                choices=OPERATORS,
                help="who holds the HaptOct: the experiment's script or a person at a "
                "browser (Meshcat)",
            )
            sub.add_argument(
                "--meshcat-port",
                type=int,
                help="Meshcat's port for --operator browser (default 7000+)",
            )
            sub.add_argument(
                "--haptoct", help="serial device of a real HaptOct (default: a simulated one)"
            )
            sub.add_argument(
                "--pacing",
                dest="master_pacing",
                choices=PACINGS,
                help=f"how the 2.5 kHz loop keeps to the wall clock: spin (one core) or sleep "
                f"(Drake's real-time rate) (default {defaults.master_pacing})",
            )
        if side == "slave":
            sub.add_argument(
                "--octarm",
                help="serial device of a real OctArm's regulators (default: a simulated arm)",
            )
            sub.add_argument(
                "--sensing",
                choices=SENSING,
                help="estimated: the slave's loops read its state and contact estimators "
                "(default ground_truth)",
            )
            sub.add_argument(
                "--law",
                choices=LAWS,
                help="the slave controller's law; mpc runs with its deadline at the controller "
                "period (default pd)",
            )
            sub.add_argument(
                "--feedforward",
                choices=FEEDFORWARDS,
                help="the PD's model feed-forward (default none)",
            )
        _add_recording_arguments(sub)
        sub.add_argument(
            "--cpu", type=int, help="run on this CPU only (Linux; default: wherever the OS puts it)"
        )
        sub.add_argument(
            "--clock-offset",
            type=float,
            help="emulate a clock this far off [s] (tries the skew check on one machine)",
        )
        sub.add_argument(
            "--config", metavar="FILE.yaml", help="settings from a YAML file (options override it)"
        )
        sub.add_argument(
            "--print-config", action="store_true", help="print the settings as YAML and exit"
        )
        sub.add_argument(
            "--key-file",
            help=f"file holding the shared key (else ${KEY_FILE_VARIABLE} or ${KEY_VARIABLE})",
        )
        sub.add_argument(
            "--summary", metavar="FILE.json", help="write the run's summary here (atomically)"
        )
        sub.add_argument(
            "--log", metavar="FILE.npz", help="write the logged signals here (atomically)"
        )
    emulate = commands.add_parser("emulate", help="serve an emulated device on a pseudo-terminal")
    emulate.add_argument("device", choices=DEVICES)
    emulate.add_argument(
        "--experiment",
        choices=EXPERIMENTS,
        default="unknown_obstacle",
        help="the experiment whose operator (haptoct) or surface (octarm) it holds",
    )
    emulate.add_argument(
        "--link", default="", help="keep a symlink here to the current pty (survives an unplug)"
    )
    emulate.add_argument(
        "--duration", type=float, help="seconds to run once enabled (default: until stopped)"
    )
    emulate.add_argument(
        "--faults", default="", help="faults to inject, e.g. 'unplug@2:0.5,garbage@3,corrupt@4:0.2'"
    )
    emulate.add_argument("--seed", type=int, default=0, help="seed of the injected faults")
    emulate.add_argument(
        "--wait-timeout", type=float, default=60.0, help="how long to wait for a PC [s]"
    )
    emulate.add_argument(
        "--summary", metavar="FILE.json", help="write the run's summary here (atomically)"
    )
    hardware = commands.add_parser(
        "hardware", help="teleoperate an OctArm with a HaptOct on serial lines"
    )
    hardware.add_argument("--haptoct", required=True, help="the HaptOct's serial device")
    hardware.add_argument("--octarm", required=True, help="the OctArm regulators' serial device")
    hardware.add_argument("--experiment", choices=EXPERIMENTS, default="unknown_obstacle")
    hardware.add_argument("--delay", type=float, default=0.0, help="emulated one-way delay [s]")
    hardware.add_argument("--duration", type=float, default=10.0, help="run length [s]")
    hardware.add_argument(
        "--wait-timeout", type=float, default=30.0, help="how long to wait for the devices [s]"
    )
    hardware.add_argument("--channel", choices=CHANNELS, default="direct")
    hardware.add_argument(
        "--sensing",
        choices=SENSING,
        default="ground_truth",
        help="estimated: the estimators on the OctArm's encoders, pressures and IMUs",
    )
    hardware.add_argument(
        "--law",
        choices=LAWS,
        default="pd",
        help="the slave controller's law; mpc runs with its deadline at the controller period",
    )
    hardware.add_argument("--feedforward", choices=FEEDFORWARDS, default="none")
    _add_recording_arguments(hardware)
    hardware.add_argument(
        "--summary", metavar="FILE.json", help="write the run's summary here (atomically)"
    )
    hardware.add_argument(
        "--log", metavar="FILE.npz", help="write the logged signals here (atomically)"
    )
    identify = commands.add_parser(
        "identify", help="fit a PCC model's stiffness, damping and torque scale to a rosbag2 bag"
    )
    identify.add_argument("--bag", metavar="DIR", help="the rosbag2 folder (required to fit)")
    identify.add_argument(
        "--mapping",
        metavar="FILE.yaml",
        help="a BagMapping: the robot, its topics and entries (--print-mapping shows one)",
    )
    identify.add_argument("--topic", help="the JointState topic of the coordinates")
    identify.add_argument("--commands", help="the topic of the commanded generalized forces")
    identify.add_argument(
        "--out", default="identified", help="where robot.yaml, identification.json, fit.png go"
    )
    identify.add_argument(
        "--print-mapping", action="store_true", help="print the mapping as YAML and exit"
    )
    return parser


def _identify_command(args) -> int:
    from continuum_drake.data.bag_identification import (
        BagMapping,
        identify_from_bag,
        write_identification,
    )

    try:
        mapping = load_config(BagMapping, filename=args.mapping) if args.mapping else BagMapping()
        changes = {}
        if args.topic:
            changes["state_topic"] = args.topic
        if args.commands:
            changes["command_topic"] = args.commands
        mapping = replace(mapping, **changes) if changes else mapping
        if args.print_mapping:
            sys.stdout.write(save_config(mapping))
            return 0
        if not args.bag:
            raise ValueError("--bag must name the rosbag2 folder to fit")
        result, log = identify_from_bag(args.bag, mapping)
        summary = write_identification(args.out, mapping, result, log)
    except ValueError as error:
        print(f"continuum-drake identify: error: {error}", file=sys.stderr)
        return 2
    print(json.dumps(_json_safe(summary), indent=2))
    print(f"wrote {os.path.join(args.out, 'robot.yaml')} (a configuration's robot: block)")
    return 0


def settings(args: argparse.Namespace) -> DistributedConfig:
    """The ``DistributedConfig`` of parsed ``args``: ``--config`` (or the defaults), then every
    option given."""
    config = (
        load_config(DistributedConfig, filename=args.config) if args.config else DistributedConfig()
    )
    given = {name: getattr(args, name) for name in OPTIONS if getattr(args, name, None) is not None}
    return replace(config, **given) if given else config


def _write_npz_atomic(path, times, signals):
    buffer = io.BytesIO()
    np.savez(buffer, times=times, **signals)
    write_bytes_atomic(path, buffer.getvalue())


def _json_safe(value):
    """``value`` with every non-finite float (a figure with no samples) as None (JSON null)."""
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _check_directories(command, *paths):
    for path in paths:
        if path is not None and not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            print(
                f"continuum-drake {command}: error: the directory of {path!r} does not exist",
                file=sys.stderr,
            )
            return False
    return True


def _finish(command, summary, summary_path):
    text = json.dumps(_json_safe(summary), indent=2, allow_nan=False)
    if summary_path:
        write_text_atomic(summary_path, text + "\n")
    print(text, file=sys.stderr if command == "emulate" else sys.stdout)
    return 0


def _write_no_peer_summary(side, error, summary_path, outcome="no_peer"):
    """Exit 3 (no peer, no device) and exit 4 (clock skew) still leave a summary: what was
    waited for and received, and the measured clock offset."""
    summary = {
        "side": side,
        "outcome": outcome,
        "error": str(error),
        "waited_for_peer_s": getattr(error, "waited", None),
        **getattr(error, "statistics", {}),
    }
    text = json.dumps(_json_safe(summary), indent=2, allow_nan=False)
    if summary_path:
        write_text_atomic(summary_path, text + "\n")
    print(text)


def _device_command(args):
    """``emulate`` and ``hardware``."""
    if args.command == "hardware":  # every error of the serial links, as it happens
        logging.basicConfig(
            level=logging.INFO,
            format="%(asctime)s.%(msecs)03d %(name)s: %(message)s",
            datefmt="%H:%M:%S",
            stream=sys.stderr,
        )
    if not _check_directories(args.command, args.summary, getattr(args, "log", None)):
        return 2
    try:
        if args.command == "emulate":
            config = EmulatorConfig(
                device=args.device,
                experiment=args.experiment,
                link=args.link,
                duration=args.duration,
                faults=args.faults,
                seed=args.seed,
                wait_timeout=args.wait_timeout,
            )
            return _finish("emulate", run_emulator(config), args.summary)
        config = HardwareTeleopConfig(
            haptoct=args.haptoct,
            octarm=args.octarm,
            experiment=args.experiment,
            delay=args.delay,
            duration=args.duration,
            wait_timeout=args.wait_timeout,
            channel=args.channel,
            sensing=args.sensing,
            law=args.law,
            feedforward=args.feedforward,
            bag=args.bag or "",
            foxglove_port=-1 if args.foxglove_port is None else args.foxglove_port,
        )
        summary, signals, times = run_hardware_teleoperation(config)
    except TimeoutError as error:
        print(f"continuum-drake {args.command}: {error}", file=sys.stderr)
        _write_no_peer_summary(args.command, error, args.summary)
        return 3
    except ValueError as error:
        print(f"continuum-drake {args.command}: error: {error}", file=sys.stderr)
        return 2
    if args.log:
        _write_npz_atomic(args.log, times, signals)
    return _finish("hardware", summary, args.summary)


def main(argv: Optional[list[str]] = None) -> int:
    """Run ``continuum-drake`` with ``argv`` (default ``sys.argv[1:]``); returns the exit
    status."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command in ("emulate", "hardware"):
        return _device_command(args)
    if args.command == "identify":
        return _identify_command(args)
    try:
        config = settings(args)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", UserWarning)
            key = load_key(args.key_file)
        for warning in caught:
            print(f"continuum-drake {args.command}: warning: {warning.message}", file=sys.stderr)
    except ValueError as error:
        print(f"continuum-drake {args.command}: error: {error}", file=sys.stderr)
        return 2
    if args.print_config:
        sys.stdout.write(save_config(config))
        return 0
    if key is None:
        print(
            f"continuum-drake {args.command}: warning: no shared key (set {KEY_VARIABLE} or "
            f"{KEY_FILE_VARIABLE}): messages are not authenticated, and any program on this "
            "network can drive the slave",
            file=sys.stderr,
        )
    if not _check_directories(args.command, args.summary, args.log):
        return 2
    try:
        summary, signals, times = run_side(args.command, config, key)
    except TimeoutError as error:  # PeerTimeout, or no HaptOct on --haptoct
        print(f"continuum-drake {args.command}: {error}", file=sys.stderr)
        _write_no_peer_summary(args.command, error, args.summary)
        return 3
    except ClockSkew as error:
        print(f"continuum-drake {args.command}: {error}", file=sys.stderr)
        _write_no_peer_summary(args.command, error, args.summary, outcome="clock_skew")
        return 4
    except ValueError as error:
        print(f"continuum-drake {args.command}: error: {error}", file=sys.stderr)
        return 2
    text = json.dumps(_json_safe(summary), indent=2, allow_nan=False)
    if args.summary:
        write_text_atomic(args.summary, text + "\n")
    if args.log:
        _write_npz_atomic(args.log, times, signals)
    print(text)
    return 0


def main_exit() -> NoReturn:
    """The console script's entry point: ``main()`` as the process's exit status."""
    sys.exit(main())


if __name__ == "__main__":
    main_exit()
