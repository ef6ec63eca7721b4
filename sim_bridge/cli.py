"""``scp-sim``: run the simulated autopilot, make worlds, or proxy a real autopilot.

    scp-sim --world forest_b --autopilot px4 --connect udpout:127.0.0.1:14540 [--gcs URL]
            [--signing-key FILE] [--home LAT,LON[,ALT]] [--speed F] [--seed N] [--record FILE]
            [--boot-time S]
            [--duration S] [--lidar-sectors N] [--lidar-fine] [faults ...]
    scp-sim world --random --seed N --out FILE | --show NAME
    scp-sim proxy --world FILE --autopilot-url URL --companion-url URL [--record FILE]
                  [--signing-key FILE]
    scp-sim calibrate --firmware px4|arducopter --out DIR | --from-csv FILE --out DIR

The only module that prints; wrong flags are argparse errors (exit 2), start-up problems a
one-line message (exit 1).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import logging
import math
import sys
from pathlib import Path

import numpy as np

from sim_bridge.physics.faults import FaultConfigError, FaultParams
from sim_bridge.signals import install_stop
from sim_bridge.sitl.calibrate import add_calibrate_parser, run_calibrate
from sim_bridge.world_cli import add_world_parser, run_world

log = logging.getLogger("sim_bridge")


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text!r}")
    return v


def _non_negative(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(v) and v >= 0):
        raise argparse.ArgumentTypeError(f"must be finite and >= 0, got {text!r}")
    return v


def _window(text: str) -> tuple[float, float]:
    parts = text.split(":")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"expected AT_S:DURATION_S, got {text!r}")
    return _non_negative(parts[0]), _non_negative(parts[1])


def _sectors(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 1 <= v <= 72:
        raise argparse.ArgumentTypeError(f"must be in [1, 72], got {v}")
    return v


def _home(text: str) -> tuple[float, ...]:
    parts = text.split(",")
    try:
        values = tuple(float(v) for v in parts)
    except ValueError:
        values = ()
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"expected LAT,LON or LAT,LON,ALT_AMSL, got {text!r}")
    if not (-90.0 <= values[0] <= 90.0 and -180.0 <= values[1] <= 180.0):
        raise argparse.ArgumentTypeError(
            f"latitude must be in [-90, 90] and longitude in [-180, 180], got {text!r}")
    return values


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--log-level", default="INFO",
                   choices=["DEBUG", "INFO", "WARNING", "ERROR"], help="logging level")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="scp-sim",
        description="Simulated PX4 / ArduPilot multicopter in a cylinder forest over MAVLink 2.",
    )
    sub = p.add_subparsers(dest="command", metavar="{world,proxy,calibrate}")
    add_world_parser(sub)
    _add_proxy_parser(sub)
    add_calibrate_parser(sub)
    p.add_argument("--world", default="forest_b", help="world name or YAML path")
    p.add_argument("--autopilot", choices=["px4", "ardupilot"], default="px4")
    p.add_argument("--vehicle", choices=["px4", "ardupilot", "ideal"],
                   help="vehicle response: the set fitted to that firmware (default: the "
                   "autopilot's own), or the ideal first-order vehicle of earlier versions")
    p.add_argument("--connect", metavar="URL",
                   help="companion link, e.g. udpout:127.0.0.1:14540, udpin:0.0.0.0:14540, "
                        "tcp:127.0.0.1:5760")
    p.add_argument("--gcs", metavar="URL", help="ground-station / pilot link (like SITL 14550)")
    p.add_argument("--signing-key", metavar="FILE",
                   help="MAVLink 2 signing key (64 hex digits, mode 0600): sign everything "
                   "and drop unsigned or wrongly signed frames, as a keyed ArduPilot does "
                   "(without it, a SETUP_SIGNING installs a key on the ardupilot personality)")
    p.add_argument("--speed", type=_positive, default=1.0,
                   help="sim time runs FACTOR x wall time (default 1)")
    p.add_argument("--seed", type=int, default=0, help="random seed (LiDAR noise, faults)")
    p.add_argument("--record", metavar="FILE", help="write the FlightRecord JSON at exit")
    p.add_argument("--boot-time", type=_non_negative, metavar="S",
                   help="sim seconds until EKF/GPS are ready (default px4 5, ardupilot 40)")
    p.add_argument("--home", type=_home, metavar="LAT,LON[,ALT]",
                   help="home latitude, longitude (degrees) and altitude AMSL (m) sent in "
                   "HOME_POSITION and GLOBAL_POSITION_INT (default: the firmware's SITL home, "
                   "PX4 Zurich 47.397742,8.545594,488, ArduPilot CMAC -35.363261,149.16523,584)")
    p.add_argument("--guid-timeout", type=_positive, metavar="S", default=3.0,
                   help="ArduPilot: GUID_TIMEOUT, how long GUIDED flies the last velocity "
                   "setpoint once they stop (default 3, the firmware default)")
    p.add_argument("--com-of-loss-t", type=_positive, metavar="S", default=1.0,
                   help="PX4: COM_OF_LOSS_T, how long OFFBOARD waits for a setpoint before its "
                   "failsafe (default 1, the firmware default)")
    p.add_argument("--duration", type=_positive, metavar="S",
                   help="stop after S sim seconds (default: run until SIGINT/SIGTERM)")
    p.add_argument("--lidar-sectors", type=_sectors, default=72,
                   help="OBSTACLE_DISTANCE sectors per message (default 72 x 5 deg)")
    p.add_argument("--lidar-fine", action="store_true",
                   help="4 messages per revolution (increment_f, angle_offset 0/90/180/270)")
    p.add_argument("--lidar-rate", type=_positive, default=10.0, metavar="HZ")
    p.add_argument("--lidar-noise", type=_non_negative, default=0.0, metavar="STD_M")
    f = p.add_argument_group("faults (times in sim seconds)")
    f.add_argument("--faults", metavar="YAML", help="fault file (keys of FaultParams)")
    f.add_argument("--loss-pct", type=_non_negative, help="packet loss, percent, both ways")
    f.add_argument("--latency-ms", type=_non_negative, help="added outgoing latency")
    f.add_argument("--lidar-dropout", type=_non_negative, metavar="P",
                   help="probability a LiDAR revolution is not sent")
    f.add_argument("--odom-freeze", type=_window, metavar="AT:DUR")
    f.add_argument("--nan-burst", type=_window, metavar="AT:DUR")
    f.add_argument("--link-drop", type=_window, metavar="AT:DUR")
    f.add_argument("--pos-jump", type=_window, metavar="AT:METRES",
                   help="estimator reset: reported north position steps by METRES at AT")
    f.add_argument("--gps-loss", type=_window, metavar="AT:DUR",
                   help="GPS lost: SYS_STATUS / EKF_STATUS_REPORT say so as the firmware does")
    _add_common(p)
    return p


def _add_proxy_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("proxy", help="virtual forest between a real autopilot and the companion",
                       description="Forward MAVLink unchanged between an autopilot and the "
                                   "companion, adding OBSTACLE_DISTANCE cast from a world.")
    q.add_argument("--world", required=True, help="world name or YAML path")
    q.add_argument("--autopilot-url", required=True, metavar="URL")
    q.add_argument("--companion-url", required=True, metavar="URL")
    q.add_argument("--record", metavar="FILE")
    q.add_argument("--signing-key", metavar="FILE",
                   help="signing key of the autopilot (64 hex digits, mode 0600): the scans "
                   "the proxy adds are signed with it, and frames from the companion that are "
                   "not validly signed are dropped before they reach the autopilot")
    q.add_argument("--lidar-sectors", type=_sectors, default=72)
    q.add_argument("--lidar-fine", action="store_true")
    q.add_argument("--lidar-rate", type=_positive, default=10.0, metavar="HZ")
    q.add_argument("--duration", type=_positive, metavar="S", help="stop after S seconds")
    q.add_argument("--position", choices=("truth", "estimate"), default="truth",
                   help="where the vehicle is, for the scans and the record: the SITL's own "
                   "state (PX4 HIL_STATE_QUATERNION, ArduPilot SIM_STATE) where it gives one, "
                   "else its estimate (default truth); or always the estimate "
                   "(LOCAL_POSITION_NED)")
    q.add_argument("--scan-outage", type=_window, default=(0.0, 0.0), metavar="AT:DUR",
                   help="send no scans for DUR s from AT s after the companion's first "
                   "setpoint (a LiDAR outage in flight)")
    q.add_argument("--seed", type=int, default=0)
    _add_common(q)


def _fault_params(args: argparse.Namespace, parser: argparse.ArgumentParser) -> FaultParams:
    base = FaultParams.from_yaml(args.faults) if args.faults else FaultParams()
    over = base.__dict__.copy()
    for flag, key in (("loss_pct", "loss_pct"), ("latency_ms", "latency_ms"),
                      ("lidar_dropout", "lidar_dropout_prob")):
        if getattr(args, flag) is not None:
            over[key] = getattr(args, flag)
    for flag, prefix in (("odom_freeze", "odom_freeze"), ("nan_burst", "nan"),
                         ("link_drop", "link_drop"), ("pos_jump", "pos_jump"),
                         ("gps_loss", "gps_loss")):
        win = getattr(args, flag)
        if win is not None:
            size = "pos_jump_m" if flag == "pos_jump" else f"{prefix}_s"
            over[f"{prefix}_at_s"], over[size] = win
    try:
        return FaultParams(**over)
    except ValueError as exc:
        parser.error(str(exc))


def run_sim(args: argparse.Namespace, parser: argparse.ArgumentParser) -> int:
    from sim_bridge.mavlink.ardupilot import ArduPilot, ardupilot_params
    from sim_bridge.mavlink.bridge import Bridge, BridgeParams, Link, open_link
    from sim_bridge.mavlink.px4 import Px4, px4_params
    from sim_bridge.physics.faults import Faults
    from sim_bridge.physics.lidar import LidarParams
    from sim_bridge.physics.sim import SimParams, Simulation
    from sim_bridge.physics.vehicles import BY_NAME
    from sim_bridge.physics.world import WorldError, load_world

    if not args.connect:
        parser.error("--connect URL is required (e.g. udpout:127.0.0.1:14540)")
    faults_p = _fault_params(args, parser)
    try:
        world = load_world(args.world)
    except WorldError as exc:
        print(f"scp-sim: {exc}", file=sys.stderr)
        return 1
    px4 = args.autopilot == "px4"
    vehicle = BY_NAME[args.vehicle or args.autopilot]
    sim = Simulation(world, SimParams(vehicle=vehicle, lidar=LidarParams(
        noise_std_m=args.lidar_noise), start_in_air=False),
        rng=np.random.default_rng(args.seed))
    if px4:
        ap_params = px4_params() if args.boot_time is None else px4_params(args.boot_time)
        ap_params = dataclasses.replace(ap_params, offboard_loss_s=args.com_of_loss_t)
    else:
        ap_params = (ardupilot_params() if args.boot_time is None
                     else ardupilot_params(args.boot_time))
        ap_params = dataclasses.replace(ap_params, guided_timeout_s=args.guid_timeout)
    if args.home is not None:
        home = dict(zip(("home_lat_deg", "home_lon_deg", "home_alt_amsl_m"), args.home,
                        strict=False))
        ap_params = dataclasses.replace(ap_params, **home)
    autopilot = Px4(ap_params, sim) if px4 else ArduPilot(ap_params, sim)
    signing = None
    if args.signing_key:
        from sim_bridge.mavlink.signing import AutopilotSigning, SigningKeyError, load_key
        try:
            signing = AutopilotSigning(load_key(args.signing_key), autopilot.name)
        except SigningKeyError as exc:
            print(f"scp-sim: {exc}", file=sys.stderr)
            return 1
    try:
        links = [Link("companion", open_link(args.connect))]
        if args.gcs:
            links.append(Link("gcs", open_link(args.gcs)))
    except ValueError as exc:
        print(f"scp-sim: {exc}", file=sys.stderr)
        return 1
    bridge = Bridge(sim, autopilot, links,
                    BridgeParams(speed=args.speed, lidar_rate_hz=args.lidar_rate,
                                 lidar_sectors=args.lidar_sectors, lidar_fine=args.lidar_fine),
                    Faults(faults_p, np.random.default_rng(args.seed + 1)), signing=signing)
    install_stop(bridge.stop)
    log.info("scp-sim world=%s autopilot=%s connect=%s gcs=%s boot_time_s=%.1f faults=%s "
             "signing=%s", world.name, args.autopilot, args.connect, args.gcs,
             ap_params.boot_time_s, faults_p if faults_p.any else "none",
             "on" if signing else "off")
    # firmware has no garbage collector: what start-up made is frozen, so a full collection
    # (every thread stopped) cannot delay a message the way it would not on the autopilot
    gc.collect()
    gc.freeze()
    try:
        bridge.run(args.duration)
    finally:
        bridge.close()
        if args.record:
            path = sim.record.to_json(Path(args.record))
            log.info("record written to %s summary=%s", path, sim.record.summary())
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=args.log_level, stream=sys.stderr,
                        format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    try:
        if args.command == "world":
            return run_world(args)
        if args.command == "proxy":
            from sim_bridge.mavlink.proxy import run_proxy
            return run_proxy(args)
        if args.command == "calibrate":
            return run_calibrate(args)
        return run_sim(args, parser)
    except FaultConfigError as exc:
        print(f"scp-sim: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
