"""The board commands: `spikearm capacity`, `export` (the loop's network on a DYNAP-SE2 board),
`board list | apply | check | record` (a board itself) and `twin`."""

import click

from ..chip.interface import open_chip
from ..chip.settings import RunSettings
from ..experiments.board import FORMATS, capacity_report, check_board, export, record_board
from ..experiments.calibrate_chip import load as load_calibration
from ..hardware import configuration, samna_board
from ..hardware.placement import Board
from ..loop.faults import Faults
from ..network.memory import Memory
from ..scorbot import protocol as P
from ..scorbot import twin
from ..scorbot.transports import broker_address
from .common import (
    CALIBRATED,
    CHIP,
    MISMATCH,
    PRESET,
    REDUNDANCY,
    SEED,
    board_target,
    cli,
    copies,
    emit,
    options,
    tasks,
    writable,
)

board_options = options(
    click.option("--coarse", type=int, default=4, show_default=True),
    click.option("--fine", type=int, default=4, show_default=True),
    click.option("--joints", type=click.IntRange(min=1), default=1, show_default=True),
    click.option("--chips", type=click.IntRange(1, 4), default=1, show_default=True),
    click.option("--no-monitor", is_flag=True, help="Use all 4 SRAM destinations (no monitoring)."),
    PRESET,
    REDUNDANCY,
)


@cli.command("capacity")
@board_options
def capacity_cmd(coarse, fine, joints, chips, no_monitor, preset, redundancy):
    """Chip resources the closed loop's network uses (as `spikearm run` builds it, offset 1), and
    the largest C, F, joints that fit."""
    emit(capacity_report(coarse, fine, joints, Board(chips, not no_monitor), redundancy=copies(preset, redundancy)))


@cli.command("export")
@board_options
@click.option("--offset", type=int, default=1, show_default=True, help="Cells commanded ahead (≥ 0).")
@click.option("--fine-threshold", type=int, default=None, help="Fine cell that requests the next point.")
@click.option("--file", type=click.Path(dir_okay=False), help="Export the network of this trajectory file's run "
                                                              "(TOML, as `spikearm run --file`).")
@click.option("--out", type=click.Path(dir_okay=False), required=True, callback=writable,
              help="Configuration file (JSON) to write.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), default="spikearm", show_default=True,
              help="spikearm: the readable file; samna: in samna's cereal JSON shape (Dynapse2Configuration). "
                   "Unverified: no public source gives samna's parameter addresses (written as 0) or its full "
                   "parameter maps (only spikearm's are written), so from_json may drop or misplace parameters; "
                   "program a board with samna_board.apply instead (docs/configuration.md). nir: a NIR graph "
                   "(HDF5); pynn: a PyNN model (JSON) and its runner (.py) beside it, with --preset paper the "
                   "authors' SpiNNaker parameters (docs/platforms.md).")
@click.option("--memory", "memory_paths", multiple=True, type=click.Path(dir_okay=False),
              help="Memory files (`spikearm memory learn`), one per joint: export each joint with its memory, "
                   "as `spikearm run --memory` simulates it.")
@CALIBRATED
def export_cmd(coarse, fine, joints, chips, no_monitor, preset, redundancy, offset, fine_threshold, file, out, fmt,
               memory_paths, calibration):
    """Place the closed loop's network on a board and write its DYNAP-SE2 configuration: the
    network `spikearm run` simulates with the same --file (or --memory, --calibrated), or --joints joints of
    --coarse × --fine."""
    memories = [Memory.load(p) for p in memory_paths]
    k = copies(preset, redundancy, memory=bool(memories))
    run_tasks = (tasks(None, None, coarse, fine, offset, None, fine_threshold, file, preset=preset, redundancy=k)
                 if file and not memories else None)
    if calibration is not None:
        if memories or file:
            raise ValueError("--calibrated exports the one joint it calibrated: drop --memory and --file")
        cal = load_calibration(calibration)
        run_tasks, k = [cal.calibrated(cal.task)], 1
    emit(export(out, fmt, Board(chips, not no_monitor), coarse, fine, joints, offset, fine_threshold, run_tasks,
                memories, k, "paper" if preset == "paper" else "derived"))


@cli.group("board")
def board_group():
    """A DYNAP-SE2 board (or --chip virtual): list, program, self-test, record the paper's sweep."""


@board_group.command("list")
def board_list_cmd():
    """The DYNAP-SE2 boards samna sees."""
    boards = samna_board.find_boards()
    if not boards:
        raise RuntimeError("samna sees no DYNAP-SE2 board: plugged in, powered, udev rules installed?")
    for k, info in enumerate(boards):
        click.echo(f"dynapse2:{k}  {info.device_type_name}  {getattr(info, 'serial_number', '')}")


@board_group.command("apply")
@click.argument("config_path", type=click.Path(exists=True, dir_okay=False))
@CHIP
@SEED
@MISMATCH
def board_apply_cmd(config_path, chip, bitfile, seed, mismatch):
    """Program a board with a configuration file (`spikearm export`, either format)."""
    config = configuration.read(config_path)
    board = open_chip(board_target(chip, bitfile), RunSettings(seed=seed, mismatch_cv=mismatch),
                      len(config["chips"]))
    try:
        board.apply(config)
    finally:
        board.close()
    click.echo(f"applied {config_path} to {board.name}: {len(config['spikearm']['outputs'])} neurons on "
               f"{len(config['chips'])} chip(s)")


@board_group.command("check")
@CHIP
@SEED
@MISMATCH
def board_check_cmd(chip, bitfile, seed, mismatch):
    """Self-test: the paper's network programmed, a burst to each input population, its answers counted."""
    result = check_board(board_target(chip, bitfile), RunSettings(seed=seed, mismatch_cv=mismatch))
    emit(result)
    if result.silent:
        raise SystemExit(1)


@board_group.command("record")
@CHIP
@SEED
@MISMATCH
@click.option("--out", type=click.Path(dir_okay=False), required=True, callback=writable,
              help="Recording to write, in the authors' format (for spikearm calibrate --recording).")
def board_record_cmd(chip, bitfile, seed, mismatch, out):
    """The paper's full-network sweep (4 × 4, offset 1, the authors' biases) on a board, written as a recording."""
    emit(record_board(out, board_target(chip, bitfile), RunSettings(seed=seed, mismatch_cv=mismatch)))


@cli.command("twin")
@click.option("--broker", default=f"127.0.0.1:{P.MQTT_PORT}", show_default=True,
              help="MQTT broker HOST:PORT, or mqtt[s]://[USER@]HOST[:PORT] (the user's password in "
                   "$SPIKEARM_MQTT_PASSWORD or the file $SPIKEARM_MQTT_PASSWORD_FILE names; mqtts: TLS).")
@click.option("--mqtt-ca", type=click.Path(dir_okay=False),
              help="With --broker mqtts://: the CA certificate (PEM) the broker's is checked against [the system's].")
@click.option("--name", default=twin.NAME, show_default=True, help="Robot name (topic prefix).")
@click.option("--dialect", type=click.Choice(list(P.DIALECTS)), default=twin.DIALECT, show_default=True,
              help="Which controllers' units and metainfo to serve (see docs/scorbot.md).")
@click.option("--udp-ref-port", type=click.IntRange(1, 65535), default=P.UDP_REF_PORT, show_default=True)
@click.option("--udp-feedback-port", type=click.IntRange(1, 65535), default=P.UDP_FEEDBACK_PORT, show_default=True)
@click.option("--feedback-host", default="127.0.0.1", show_default=True,
              help="Host the encoder counters go to over UDP (the bridge's fixed destination).")
@click.option("--udp-feedback-ms", type=click.FloatRange(1, 1000), default=twin.TICK_S * 1e3, show_default=True,
              help="Period of the UDP counters.")
@click.option("--udp-apply-ms", type=click.FloatRange(0, 1000), default=P.UDP_APPLY_S * 1e3, show_default=True,
              help="Time the bridge takes to apply one reference packet.")
@click.option("--home-s", type=click.FloatRange(0, 300), default=None,
              help="Home search time, s (J3, J2, J1, J4; mocked: J2, J3, J1); default the dialect's ("
                   + ", ".join(f"{name} {b.home_s:g}" for name, b in twin.BEHAVIOURS.items())
                   + "; the real arm takes 15 s or more).")
@click.option("--position-stream", is_flag=True, help="Extra: report the position on moved every 50 ms.")
@click.option("--error-replies", is_flag=True, help="Extra: answer refusals with error: true and a reason.")
@click.option("--faults", help="Faults on the arm's side (seeded by --seed): encoder_noise_counts, encoder_stuck_s, "
                               "feedback_gap_s (DURATION@START from the twin's start), drop_ref, jitter_ms.")
@click.option("--seed", type=click.IntRange(min=0), default=0, show_default=True, help="Seed of the faults' draws.")
def twin_cmd(broker, mqtt_ca, name, dialect, udp_ref_port, udp_feedback_port, feedback_host, udp_feedback_ms,
             udp_apply_ms, home_s, position_stream, error_replies, faults, seed):
    """Serve a simulated ED-Scorbot on the MQTT controller protocol and the UDP link, in real time."""
    injected = Faults.parse(faults or "", seed=seed).on_the_arm()
    host, port, access = broker_address(broker, mqtt_ca)
    extras = [e for e, on in zip(twin.EXTRAS, (position_stream, error_replies)) if on]
    served = twin.Twin((host, port), name, udp_ref_port, udp_feedback_port, home_s=home_s,
                       feedback_host=feedback_host, dialect=dialect, extras=extras, udp_apply_s=udp_apply_ms / 1e3,
                       udp_feedback_period_s=udp_feedback_ms / 1e3, faults=injected)
    served.access = access
    served.say = lambda line: click.echo(f"spikearm: {line}", err=True)
    served.start()
    click.echo(f"twin {name} ({dialect}): MQTT {broker} (topics metainfo, {name}/commands, {name}/moved), "
               f"UDP references on :{udp_ref_port}, counters to {feedback_host}:{udp_feedback_port}; Ctrl-C stops")
    served.serve_forever()  # a server, not a result: it runs until stopped
