"""``scp-sim calibrate``: record velocity step responses on real firmware (or any autopilot
URL), fit the stand-in's vehicle model to them and write the evidence.

    scp-sim calibrate --firmware px4 --out docs/vehicle      # PX4 SITL from ../shared/sitl
    scp-sim calibrate --firmware arducopter --out docs/vehicle
    scp-sim calibrate --from-csv docs/vehicle/px4_steps.csv --out docs/vehicle   # refit only

Writes ``KIND_steps.csv`` (the recording), ``KIND_fit.json`` (fitted VehicleParams fields,
RMS error, per-manoeuvre figures of firmware and model) and ``step_response.png`` (every
recording in DIR against its fit, when matplotlib is installed).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import sys
import tempfile
from pathlib import Path

from sim_bridge.physics import vehicles
from sim_bridge.sitl import steps
from sim_bridge.sitl.client import AutopilotClient, ClientError

log = logging.getLogger(__name__)
KIND_PERSONALITY = {"px4": "px4", "arducopter": "ardupilot"}


def add_calibrate_parser(sub: argparse._SubParsersAction) -> None:
    q = sub.add_parser("calibrate", help="fit the simulated vehicle to real firmware",
                       description="Record velocity step responses on SITL firmware, fit "
                                   "the vehicle model and write CSV, JSON and a plot.")
    src = q.add_mutually_exclusive_group(required=True)
    src.add_argument("--firmware", choices=sorted(KIND_PERSONALITY))
    src.add_argument("--from-csv", metavar="FILE", help="refit an earlier recording")
    q.add_argument("--out", required=True, metavar="DIR")
    q.add_argument("--sitl-dir", metavar="DIR", help="SITL folder (default ../shared/sitl)")
    q.add_argument("--repeat", type=int, default=3, metavar="N",
                   help="fly the step program N times in one session (default 3)")


def record_firmware(kind: str, sitl_dir: Path | None, repeat: int) -> steps.StepRecord:
    from sim_bridge.sitl import firmware as fw

    work = Path(tempfile.mkdtemp(prefix=f"scp-calibrate-{kind}-"))
    firmware = (fw.start_px4(work, sitl_dir) if kind == "px4"
                else fw.start_arducopter(work, port=fw.free_udp_port(), instance=7,
                                         sitl_dir=sitl_dir))
    with firmware:
        client = AutopilotClient(firmware.connect())
        steps.take_off(client)
        program = steps.repeated(steps.default_program(), repeat)
        return steps.fly_program(client, program, f"{kind} SITL ({work})")


def fit_record(kind: str, record: steps.StepRecord) -> dict:
    from sim_bridge.sitl import fit  # scipy.optimize: only when fitting

    personality = KIND_PERSONALITY[kind]
    base = vehicles.BY_NAME[personality]
    fields = fit.FIELDS_SHAPED if base.shape_tau_s > 0 else fit.FIELDS_UNSHAPED
    params, err = fit.fit(record, base, fields)
    drift_m_s, drift_tau_s = fit.fit_drift(record)
    model = fit.simulate(params, record)
    return {
        "firmware": kind, "source": record.source, "rms_m_s": round(err, 4),
        "fitted": {k: getattr(params, k) for k in fields},
        "drift": {"drift_m_s": round(drift_m_s, 3), "drift_tau_s": round(drift_tau_s, 2)},
        "band": fit.BANDS[personality],
        "band_violations": fit.band_violations(record, model, fit.BANDS[personality]),
        "firmware_metrics": [dataclasses.asdict(m) for m in fit.metrics(record)],
        "model_metrics": [dataclasses.asdict(m) for m in fit.metrics(model)],
    }


def plot(out_dir: Path) -> Path | None:
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        log.warning("matplotlib not installed: no plot")
        return None
    from sim_bridge.sitl import fit

    fits = sorted(out_dir.glob("*_fit.json"))
    fig, axes = plt.subplots(len(fits), 1, figsize=(11, 3.4 * len(fits)), squeeze=False)
    for ax, path in zip(axes[:, 0], fits, strict=True):
        info = json.loads(path.read_text())
        kind = info["firmware"]
        rec = steps.StepRecord.from_csv(out_dir / f"{kind}_steps.csv")
        params = dataclasses.replace(vehicles.BY_NAME[KIND_PERSONALITY[kind]], **info["fitted"])
        model = fit.simulate(params, rec)
        for k, axis in enumerate(("north", "east")):
            ax.plot(rec.t_s, rec.vel_sp_ned_m_s[:, k], ":", color=f"C{k}", lw=1)
            ax.plot(rec.t_s, rec.vel_ned_m_s[:, k], color=f"C{k}", lw=1.2,
                    label=f"{kind} SITL v_{axis}")
            ax.plot(rec.t_s, model.vel_ned_m_s[:, k], "--", color="k", lw=0.9,
                    label="fitted model" if k == 0 else None)
        ax.set_title(f"{kind}: velocity steps (dotted: setpoint), model RMS error "
                     f"{info['rms_m_s']:.3f} m/s")
        ax.set_xlabel("s")
        ax.set_ylabel("m/s")
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize=8, ncol=3)
    fig.tight_layout()
    out = out_dir / "step_response.png"
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def run_calibrate(args: argparse.Namespace) -> int:
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    try:
        if args.from_csv:
            record = steps.StepRecord.from_csv(Path(args.from_csv))
            kind = record.source.split()[0]
            if kind not in KIND_PERSONALITY:
                print(f"scp-sim calibrate: {args.from_csv}: source {record.source!r} names no "
                      f"firmware ({', '.join(KIND_PERSONALITY)})", file=sys.stderr)
                return 1
        else:
            kind = args.firmware
            if not 1 <= args.repeat <= 10:
                print("scp-sim calibrate: --repeat must be 1..10", file=sys.stderr)
                return 2
            record = record_firmware(kind, Path(args.sitl_dir) if args.sitl_dir else None,
                                     args.repeat)
    except (ClientError, OSError, RuntimeError, ValueError) as exc:
        print(f"scp-sim calibrate: {exc}", file=sys.stderr)
        return 1
    record.to_csv(out_dir / f"{kind}_steps.csv")
    info = fit_record(kind, record)
    (out_dir / f"{kind}_fit.json").write_text(json.dumps(info, indent=1) + "\n")
    png = plot(out_dir)
    print(json.dumps({"firmware": kind, "rms_m_s": info["rms_m_s"], "fitted": info["fitted"],
                      "band_violations": info["band_violations"],
                      "plot": str(png) if png else None}))
    return 0
