"""``nbvs sim-daq``: a simulated NI-DAQmx board served over NI's gRPC API on 127.0.0.1.

Any nidaqmx program reaches it with
``nidaqmx.Task("ao", grpc_options=nidaqmx.GrpcSessionOptions(grpc.insecure_channel(ADDR), "ao"))``.
Dev1: ao0 -> amplifier -> piezo -> simulated plant -> photodiode on ai0; ai1 = ao0 looped
back; ao1 = stage x (soft sample below --hard-x-m, hard reference at/above); ao2 = stage z
(raises the sample: the surface nears the tip); the inputs see the outputs --latency-samples
late.  A finite AI task on its own clock records the plant at rest (noise, thermal motion).
Prints ``sim-daq: listening on 127.0.0.1:PORT`` once ready; SIGINT/SIGTERM stop it (exit 0).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from ..core.model.rig import HARD_REFERENCE_FROM_X_M, STAGE_GAIN_M_PER_V, STAGE_Z_GAIN_M_PER_V
from . import argtypes

FAULT_HELP = (
    "inject a fault, KIND@N (N: samples per channel since start, all tasks; fires once; "
    "repeatable): underflow@N = the AO generation stops after N samples (-200290 on the "
    "next AO write/stop/status); read-timeout@N = the acquisition stalls after N AI samples "
    "(reads time out, -200284); overflow@N = the AI buffer overflows after N AI samples "
    "(-200279); exit@N = the server process dies (exit 3) after N AO samples"
)


def register(sub) -> None:
    p = sub.add_parser(
        "sim-daq",
        help="simulated NI-DAQmx device (gRPC server for the nidaqmx library)",
        description=__doc__.split("\n\n")[0],
    )
    p.add_argument(
        "--port", type=argtypes.int_in(0, 65535), default=0, help="TCP port (0 = any free one)"
    )
    p.add_argument(
        "--realtime",
        action="store_true",
        help="honest timing: samples are readable at the sample rate, not earlier; "
        "unread AI overflows, unfed AO underflows (default: as fast as the client allows)",
    )
    p.add_argument("--rig-file", type=Path, default=None, help="rig description YAML for the plant")
    p.add_argument(
        "--latency-samples",
        type=argtypes.int_in(0, 100_000),
        default=3,
        help="AO->AI board latency in samples (default 3)",
    )
    p.add_argument(
        "--amplifier-gain",
        type=argtypes.float_in(1e-3, 1e4, "V/V"),
        default=15.0,
        help="piezo volts per AO volt (default 15: +-10 V AO = +-150 V piezo)",
    )
    p.add_argument(
        "--stage-gain",
        type=argtypes.float_in(1e-12, 1.0, "m/V"),
        default=STAGE_GAIN_M_PER_V,
        help=f"stage x per ao1 volt (default {STAGE_GAIN_M_PER_V:g} m/V, like xy_stage)",
    )
    p.add_argument(
        "--stage-z-gain",
        type=argtypes.float_in(1e-12, 1.0, "m/V"),
        default=STAGE_Z_GAIN_M_PER_V,
        help=f"stage z per ao2 volt (default {STAGE_Z_GAIN_M_PER_V:g} m/V, like "
        "xy_stage's z_gain_m_per_v)",
    )
    p.add_argument(
        "--hard-x-m",
        type=argtypes.float_in(-1.0, 1.0, "m"),
        default=HARD_REFERENCE_FROM_X_M,
        help="stage x at/above which the tip is on the hard reference "
        f"(default {HARD_REFERENCE_FROM_X_M:g} m: xy_stage puts it at 5 mm)",
    )
    p.add_argument(
        "--noise-v-rms",
        type=argtypes.float_in(0.0, 10.0, "V"),
        default=None,
        help="photodiode noise (default: the rig's, 0.5 mV)",
    )
    p.add_argument("--seed", type=argtypes.int_in(0, 2**32 - 1), default=None, help="noise seed")
    p.add_argument(
        "--reset-on-start",
        action="store_true",
        help="re-approach (plant at rest) at every AO start, like sim_plant per run",
    )
    p.add_argument(
        "--stall-underflow-s",
        type=argtypes.float_in(0.001, 3600.0, "s"),
        default=1.0,
        help="without --realtime: a starved continuous AO underflows after this (default 1 s)",
    )
    p.add_argument("--fault", action="append", default=[], metavar="KIND@N", help=FAULT_HELP)
    p.add_argument(
        "--exit-after-samples",
        type=argtypes.int_in(0, 2**62),
        default=None,
        metavar="N",
        help="same as --fault exit@N",
    )
    p.add_argument("--verbose", action="store_true", help="log every RPC on stderr")
    p.set_defaults(func=run)


def _options(args: argparse.Namespace):
    """ServerOptions from the flags; ValueError (one line) for a bad rig file or fault."""
    from dataclasses import fields, replace

    from ..backends.simdaq import FaultPlan, ServerOptions, Wiring
    from ..backends.simdaq.chain import DEFAULT_HARD_X_M, DEFAULT_STAGE_GAIN_M_PER_V
    from ..core.physics.at_rest import AtRest
    from ..core.physics.plant import PlantConfig
    from ..graph import ros_name

    plant = PlantConfig()
    at_rest = AtRest()
    if args.rig_file is not None:
        from ..io.rig_file import load_rig_file

        rig = load_rig_file(args.rig_file)
        plant = rig.plant
        # the board's record at rest is sim_plant's: the rig file's lever and vdW pull
        sim = rig.overrides.get("sim_plant", {})
        names = [f.name for f in fields(AtRest) if ros_name(f.name) in sim]
        at_rest = AtRest(**{name: float(sim[ros_name(name)]) for name in names})
    if args.noise_v_rms is not None:
        plant = replace(plant, noise_V_rms=args.noise_v_rms)
    if args.seed is not None:
        plant = replace(plant, seed=args.seed)
    stage_gain = args.stage_gain
    wiring = Wiring(
        plant=plant,
        amplifier_gain_V_per_V=args.amplifier_gain,
        latency_samples=args.latency_samples,
        stage_gain_m_per_V=DEFAULT_STAGE_GAIN_M_PER_V if stage_gain is None else stage_gain,
        hard_x_m=DEFAULT_HARD_X_M if args.hard_x_m is None else args.hard_x_m,
        reset_on_start=args.reset_on_start,
        stage_z_gain_m_per_V=args.stage_z_gain,
        at_rest=at_rest,
    )
    faults = FaultPlan.from_specs(args.fault, args.exit_after_samples)
    return ServerOptions(
        port=args.port,
        realtime=args.realtime,
        wiring=wiring,
        faults=faults,
        stall_underflow_s=args.stall_underflow_s,
    )


def run(args: argparse.Namespace) -> int:
    import logging
    import os

    from ..procs import PARENT_PID_VAR, die_with_parent, interrupt_on_termination

    if PARENT_PID_VAR in os.environ:  # started by a launcher (nbvs demo): die with it
        die_with_parent()
    interrupt_on_termination()
    try:
        options = _options(args)
    except (ValueError, OSError) as e:
        print(f"nbvs sim-daq: error: {e}", file=sys.stderr)
        return 2
    try:
        from ..backends.simdaq import serve
    except ImportError as e:
        print(
            f"nbvs sim-daq: error: {e}; install the extra: pip install 'nbvs_ros[daq]'",
            file=sys.stderr,
        )
        return 2
    logging.basicConfig(
        level=logging.DEBUG if args.verbose else logging.WARNING,
        format="sim-daq %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    server = device = None
    try:
        try:
            server, port, device = serve(options)
        except OSError as e:
            print(f"nbvs sim-daq: error: {e}", file=sys.stderr)
            return 2
        print(f"sim-daq: listening on 127.0.0.1:{port}", flush=True)
        while True:
            time.sleep(0.2)
    except KeyboardInterrupt:
        return 0
    finally:
        if server is not None and device is not None:
            device.shutdown()  # ends every blocked read/write/wait: no thread holds the exit
            server.stop(grace=0.5).wait(2.0)
